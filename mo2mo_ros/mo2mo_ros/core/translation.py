"""The translation interface: ``translate(motion) -> Motion``, a non-expert motion in, an
expert-like one out.

Everything that translates implements it, so transfer, evaluate and the benches take any of them
side by side: the GAN (core.gan.translate.Translator, its generator chosen by name in
config/gan.yaml, networks.GENERATORS), the no-model reference that copies the nearest training
expert (tools.transfer.NearestExpertCopy), the upper reference (a GAN trained on the character
itself), and bench_transfer's shape oracle. A new one is one class with this method.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

from .motion import Motion


@runtime_checkable
class MotionTranslator(Protocol):
    def translate(self, motion: Motion) -> Motion:
        """The expert-like version of `motion`, starting at its first stamp: on the input's
        timeline with its time stamps, or on the expert's (labels['timeline'] 'expert') at its
        sample rate and as long as an expert would take."""
