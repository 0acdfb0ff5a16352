"""Synthetic calligraphy operator: a planned hand path, the hand's impedance, and skill metrics.

The paper's demonstrations come from a human writing through the leader robot; here a synthetic
hand stands in for the human, following a plan through an impedance. Skill lives in the plan: a
profile (config/operator_profiles.yaml) and a character (config/characters.yaml). One module per
concept, imported by name (this package re-exports nothing):

- profiles: the characters' strokes and the skill profiles, their types and their loading;
- plan: what a plan is (HandPlan, its StrokeSpans) and what a trial was asked to write (TrialTask);
- planner: plan_writing (one trial), plan_counterpart, trial_task and the shape / layout draws;
- geometry, builder: the stroke paths (splines) and the sample-by-sample plan timeline;
- hand: the hand's impedance to the plan (HandImpedance);
- features: the modelled features measured again on a plan or a recorded Motion.

Frame: SI units, z up, the paper at z = 0. Deterministic given the seed. ROS-free.
"""
