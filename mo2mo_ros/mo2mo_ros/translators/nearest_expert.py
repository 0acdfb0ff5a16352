"""The nearest training expert, copied: the reference every translator is set beside (the
copied-expert row of Table II, transfer and the benches: what replaying an expert gives)."""
from __future__ import annotations

from ..core.motion import Motion


class NearestExpertCopy:
    """The no-model reference (a MotionTranslator): 'translates' a motion
    into the training expert nearest to it (the pairing distance of training), aligned onto the
    input's time axis as training targets are. On the training character this is what a model
    reproducing its targets reaches; on another character it writes the training character: the
    task is not taken from the input."""

    path = sha256 = None

    def __init__(self, experts: list[Motion], config):
        from .gan.dataset import to_model_rate
        self.config = config
        self.experts = [to_model_rate(m, config) for m in experts]

    def translate(self, motion: Motion) -> Motion:
        from .gan.dataset import align_onto, pair_with_experts
        at_rate = motion.resampled(self.config.sample_rate_hz)
        pair, = pair_with_experts([at_rate], self.experts, self.config.dtw_window_samples)
        aligned = align_onto(at_rate, self.experts[pair.expert_index],
                             self.config.dtw_window_samples, self.config.alignment_axes,
                             self.config.alignment_smoothing_samples)
        return Motion.from_channels(aligned.t, aligned.channels(),
                                    {'skill': 'generated'}).at_times(motion.t)
