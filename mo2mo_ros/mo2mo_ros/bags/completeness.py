"""Whether a bag holds a whole trial: its writer closed it (recovery.bag_is_closed's check: an
MCAP summary in every file, messages on the topic) and no label says it was cut short
(metadata.cut_short_reason: a recording interrupted before its trial ended)."""
from __future__ import annotations

from pathlib import Path

from mo2mo_ros.bags.errors import BagError
from mo2mo_ros.bags.metadata import cut_short_reason, read_labels
from mo2mo_ros.bags.recovery import bag_is_complete as _writer_closed
from mo2mo_ros.core.names import LEADER_MOTION


def bag_cut_short(path) -> str | None:
    """Why the bag at path was cut short (its labels say so), or None: a whole bag, or one whose
    metadata cannot be read (bag_is_complete says False for that one all the same)."""
    try:
        return cut_short_reason(read_labels(Path(path)))
    except (BagError, OSError):
        return None


def bag_is_complete(path, topic: str = LEADER_MOTION) -> bool:
    """A whole trial: a bag its writer closed (every file it lists ends in an MCAP summary, the
    metadata counts messages on `topic`) and not labelled cut short. Reads no message, so
    checking the 100 bags of a transfer costs seconds, not minutes."""
    return _writer_closed(path, topic) and bag_cut_short(path) is None
