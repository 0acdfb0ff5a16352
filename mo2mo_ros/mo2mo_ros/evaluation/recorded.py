"""Recorded motions for the card: bags read and grouped by task and label (load_labelled), a
replay bag read on the follower's topic. ROS-free."""
from __future__ import annotations

import sys

from ..characters import find_character
from ..core.names import FOLLOWER_MOTION, LEADER_MOTION


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------

#: Bags the demo writes when the follower replays a translation (controller ~/replay): their
#: 'skill' label is the translation's, so they are told apart by name and read on REPLAY_TOPIC.
REPLAY_PREFIX = 'replay_'
REPLAY_TOPIC = FOLLOWER_MOTION


def load_labelled(bags, topic: str = LEADER_MOTION, label_key: str = 'skill',
                  character: str | None = None, replay_topic: str = REPLAY_TOPIC) -> dict:
    """{task: {label: [Motion]}} from bags (folders searched), grouped by the bag's `task` and
    its label_key label ('skill': expert / non-expert / generated; a translation bag is
    labelled 'generated'); a replay bag (named replay_*) is read on replay_topic (the follower
    writing the translation) and labelled '<its label> replay'. Bags of another character than
    `character` (when given) and bags without the topic are skipped with a note on stderr."""
    from ..bags import BagError, find_bags, read_labels, read_motion
    grouped = {}
    wanted = find_character(character).name if character else None
    for bag in find_bags(bags):
        labels = read_labels(bag)
        task = labels.get('task') or labels.get('character') or ''
        if wanted is not None and task and find_character(task).name != wanted:
            continue
        replay = bag.name.startswith(REPLAY_PREFIX)
        try:
            motion = read_motion(bag, replay_topic if replay else topic)
        except BagError as error:
            print(f'skill_card: skipped {bag.name}: {error}', file=sys.stderr)
            continue
        motion.labels['bag'] = bag.name
        label = str(labels.get(label_key) or 'unlabelled') + (' replay' if replay else '')
        grouped.setdefault(character or task, {}).setdefault(label, []).append(motion)
    return grouped
