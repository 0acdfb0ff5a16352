"""Moved to mo2mo_ros.evaluation (issue 32), split by concept (strokes, endings, analysis, metrics,
card, plot, recorded), its command line to mo2mo_ros.tools.skill_card: every name of the old module,
re-exported (the same objects: METRICS is the one registry) until its last importer moves."""
# ruff: noqa: F401
import sys

from mo2mo_ros.evaluation.strokes import (SKIP_COST, _gaussian, _hysteresis, _runs,
                                          _unit_box, _writing_mask, match_strokes,
                                          pressing_force, segment_contacts,
                                          segment_strokes, SegmentationParams, Stroke,
                                          uniform, Writing)
from mo2mo_ros.evaluation.endings import (_arc, classify_ending, ending_features,
                                          EndingParams)
from mo2mo_ros.evaluation.analysis import analyse
from mo2mo_ros.evaluation.metrics import (BLOT_BASELINE_S, BLOT_CORNER_DEG,
                                          BLOT_CORNER_M, BLOT_END_FRACTION,
                                          BLOT_EXCESS_N, HESITATION_S,
                                          HESITATION_SPAN, HOOK_SHARE, JERK_SIGMA_S,
                                          METRICS, PROFILE_POINTS, _band, _blots,
                                          _duration, _ending_right, _hesitations,
                                          _jerk, _jerk_rms, _one_contact, _pace_cv,
                                          _pressure_r, _stroke_count_right,
                                          _stroke_duration, _tremor, blot_peaks,
                                          corner_near, hesitation_runs, Metric,
                                          metric, pressure_profile, turn_at,
                                          writing_metrics)
from mo2mo_ros.evaluation.card import (_fmt, _summarise, format_card, LabelCard,
                                       skill_card, SkillCard)
from mo2mo_ros.evaluation.plot import ENDING_COLOURS, plot_card
from mo2mo_ros.evaluation.recorded import (REPLAY_PREFIX, REPLAY_TOPIC, load_labelled)
from mo2mo_ros.tools.skill_card import main

if __name__ == '__main__':
    sys.exit(main())
