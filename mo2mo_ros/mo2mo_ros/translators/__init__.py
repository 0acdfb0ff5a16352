"""Translators: whatever turns a non-expert motion into an expert-like one (issue 32's
`translators/` room; the MotionTranslator seam is core.translation's, for now).

* ``expert_hand.ExpertHand``: each stroke of the input written again with the training expert's
  hand (issue 28).
"""
