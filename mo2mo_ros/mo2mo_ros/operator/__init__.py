"""Synthetic calligraphy operator: a planned hand path, the hand's impedance, and skill metrics.

The paper's demonstrations come from a human writing through the leader robot; here a synthetic
hand stands in for the human, following a plan through an impedance. Skill lives in the plan: a
profile (config/operator_profiles.yaml) and a character (config/characters.yaml). One module per
concept; the seam (`from mo2mo_ros.operator import plan_writing`) re-exports what users need:

- profiles: the skill profiles, their type and their loading (what is written, the Character,
  is the characters room's: mo2mo_ros.characters);
- plan: what a plan is (HandPlan, its StrokeSpans) and what a trial was asked to write (TrialTask);
- planner: plan_writing (one trial), plan_counterpart, trial_task and the shape / layout draws;
- geometry, builder: the stroke paths (splines) and the sample-by-sample plan timeline;
- hand: the hand's impedance to the plan (HandImpedance);
- features: the modelled features measured again on a plan or a recorded Motion.

Frame: SI units, z up, the paper at z = 0. Deterministic given the seed. ROS-free.
"""
from mo2mo_ros.operator.features import contact_segments, measure_features, stroke_endpoints
from mo2mo_ros.operator.hand import HandImpedance
from mo2mo_ros.operator.plan import HandPlan, StrokeSpan, TrialTask
from mo2mo_ros.operator.planner import plan_counterpart, plan_writing, trial_task
from mo2mo_ros.operator.profiles import OperatorProfile, as_profile, load_profiles

__all__ = ['HandImpedance', 'HandPlan', 'OperatorProfile', 'StrokeSpan', 'TrialTask', 'as_profile',
           'contact_segments', 'load_profiles', 'measure_features', 'plan_counterpart',
           'plan_writing', 'stroke_endpoints', 'trial_task']
