"""Translators: whatever turns a non-expert motion into an expert-like one (issue 32's
`translators/` room), opened by its seam (translators.base):

* ``MotionTranslator``: ``translate(motion) -> Motion``, what every translator implements;
* ``load_translator(path)``: a translator file loaded by what it is (``TRANSLATORS``, kinds
  added with ``register_translator``): ``gan`` (a checkpoint of translators/gan, the paper's model) and
  ``expert_hand`` (``expert_hand.ExpertHand``: each stroke of the input written again with the
  training expert's hand, issue 28), both in translators.builtin;
* ``nearest_expert.NearestExpertCopy``: the no-model reference, the nearest training expert
  copied onto the input's time axis (fitted on motions, not loaded from a file).
"""
from .base import (DEFAULT_TRANSLATOR, TRANSLATORS, Loaded, MotionTranslator, TranslatorKind,
                   kind_of, load_translator, register_translator)
from . import builtin  # noqa: E402,F401 - the project's own kinds (light: torch when a GAN loads)

__all__ = ['DEFAULT_TRANSLATOR', 'TRANSLATORS', 'Loaded', 'MotionTranslator', 'TranslatorKind',
           'kind_of', 'load_translator', 'register_translator']
