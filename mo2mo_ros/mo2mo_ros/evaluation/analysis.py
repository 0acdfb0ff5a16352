"""A motion analysed: segmented into strokes, each stroke's ending recognised and the strokes
matched to the character's (analyse); what every metric reads. ROS-free."""
from __future__ import annotations

import numpy as np

from ..characters import Character, find_character
from ..core.motion import Motion
from .endings import EndingParams, classify_ending, ending_features
from .strokes import (SegmentationParams, Writing, _gaussian, match_strokes, pressing_force,
                      segment_strokes, uniform)


# ----------------------------------------------------------------------------------------------
# 5. A motion analysed
# ----------------------------------------------------------------------------------------------

def analyse(motion: Motion, character=None, params: SegmentationParams | None = None,
            ending_params: EndingParams | None = None) -> Writing:
    """A motion (or a HandPlan, as its ideal follower motion) segmented into strokes, each
    stroke's ending recognised and matched to the character's strokes (a name, a Character, or
    None: the motion's 'task' label). Metrics are computed by skill_card / writing_metrics."""
    if hasattr(motion, 'as_ideal_motion'):
        character = character or motion.character
        motion = motion.as_ideal_motion()
    params = params or SegmentationParams()
    motion = uniform(motion)
    if character is None:
        character = motion.labels.get('task') or motion.labels.get('character') or None
    if character is not None and not isinstance(character, Character):
        character = find_character(str(character))
    dt = float(np.median(np.diff(motion.t))) if len(motion) > 1 else 1e-3
    strokes = segment_strokes(motion, params)
    contact = np.zeros(len(motion), bool)
    for s in strokes:
        for a, b in s.contacts:
            contact[a:b] = True
    sigma = params.speed_sigma_s / dt
    vel = np.gradient(motion.position[:, :2], dt, axis=0) if len(motion) > 1 else \
        np.zeros((len(motion), 2))
    speed = np.hypot(_gaussian(vel[:, 0], sigma), _gaussian(vel[:, 1], sigma))
    writing = Writing(motion, _gaussian(pressing_force(motion), params.smoothing_s / dt), speed,
                      contact, strokes, character, params)
    for s in strokes:
        s.ending_features = ending_features(writing, s, ending_params)
        s.ending = classify_ending(s.ending_features, ending_params)
    match_strokes(writing)
    return writing
