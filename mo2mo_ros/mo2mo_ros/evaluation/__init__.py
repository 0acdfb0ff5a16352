"""The evaluation room: DTW distances (dtw) and the skill report card, what a calligraphy teacher
judges, measured from the motion alone (its command line: tools/skill_card.py).

Per stroke and per character, for any labelled lists of motions (non-expert, generated,
counterpart ...): the ending achieved (tome / hane / harai, recognised from the lift, never read
from a plan), the pressure shape (correlation with the reference label's), the writing duration,
hesitations, tremor, pace unevenness, stroke continuity (one contact per stroke), smoothness (rms
jerk) and blots. The character (its StrokeSpecs: how many strokes, which ending each) is used to
*score* what was found, never to steer what is found.

Pipeline, each step a function of its own with its law in its docstring:
  1. pressing_force: the down-force on the paper whatever the robot's sign convention;
  2. segment_strokes: contacts robust to force-sensor noise and to the leader's inertial force
     spikes (smoothing, hysteresis, a height gate, minimum contact / gap durations), grouped into
     strokes at the pen-up travels;
  3. match_strokes: found strokes against the character's, in order, or by a monotone alignment
     of their start / end points when the counts differ;
  4. classify_ending: tome / hane / harai from the lift's speed, the dwell before it and the
     hook turn at the end of the path;
  5. the metrics (METRICS): each one a function registered with @metric, summarised over trials
     by skill_card(), written as markdown by format_card() and drawn by plot_card().

Conventions: SI units (m, s, N) in every computed value unless the key or the metric's unit says
otherwise (`tremor_mm`, rates in %); the paper surface at z = 0, z up; motions are resampled onto a
uniform grid at their own median sample rate before anything is differentiated. ROS-free.

Modules, one concept each: dtw (per-axis DTW, DEFINITION); strokes (pressing_force,
segment_strokes, match_strokes); endings (ending_features, classify_ending); analysis (analyse);
metrics (Metric, @metric, METRICS, writing_metrics: one metric per function); card (skill_card,
SkillCard, format_card); plot (plot_card, the one importing matplotlib); recorded
(load_labelled: bags grouped by task and label). A new metric is one function in metrics.py with
its @metric line.

The seam: `from mo2mo_ros.evaluation import skill_card, format_card, METRICS, metric`.
"""
from mo2mo_ros.evaluation.analysis import analyse
from mo2mo_ros.evaluation.card import LabelCard, SkillCard, format_card, skill_card
from mo2mo_ros.evaluation.endings import EndingParams, classify_ending, ending_features
from mo2mo_ros.evaluation.metrics import METRICS, Metric, metric, writing_metrics
from mo2mo_ros.evaluation.strokes import (SegmentationParams, Stroke, Writing, match_strokes,
                                          pressing_force, segment_strokes)

__all__ = ['METRICS', 'EndingParams', 'LabelCard', 'Metric', 'SegmentationParams', 'SkillCard',
           'Stroke', 'Writing', 'analyse', 'classify_ending', 'ending_features', 'format_card',
           'match_strokes', 'metric', 'pressing_force', 'segment_strokes', 'skill_card',
           'writing_metrics']
