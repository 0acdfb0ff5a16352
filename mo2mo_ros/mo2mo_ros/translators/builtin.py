"""The project's own translator kinds, registered with translators.base.register_translator:

* ``gan``: the paper's GAN (gan/: ``define_G`` by name in config/gan.yaml), a safetensors
  checkpoint from ``mo2mo train`` (torch is imported only when one is loaded);
* ``expert_hand``: translators.expert_hand.ExpertHand, a JSON file from ``mo2mo train
  --translator expert_hand`` or ``transfer`` (expert_hand.json).
"""
from __future__ import annotations

import math
from pathlib import Path
import re

from ..core.names import AXES
from .base import Loaded, TranslatorKind, register_translator

#: Most samples at the translator's rate one request may translate (a checkpoint asking 1 MHz).
MAX_MODEL_SAMPLES = 2_000_000
#: Most values in the GAN's input windows of one request (800 MB as float64).
MAX_WINDOW_VALUES = 100_000_000
#: [B] a safetensors header longer than this is no checkpoint of ours
MAX_SAFETENSORS_HEADER = 100_000_000


def check_samples(motion, rate_hz: float) -> None:
    if motion.duration * rate_hz > MAX_MODEL_SAMPLES:
        raise ValueError(f'motion of {motion.duration:.1f} s at the translator\'s rate of '
                         f'{rate_hz:g} Hz is more than {MAX_MODEL_SAMPLES:,} samples')


def _is_safetensors(head: bytes) -> bool:
    # safetensors: an 8-byte little-endian header length, then the JSON header
    return (len(head) >= 9 and head[8:9] == b'{'
            and 2 <= int.from_bytes(head[:8], 'little') <= MAX_SAFETENSORS_HEADER)


def check_generator_fits(path) -> None:
    """Refuse a checkpoint whose config asks for another generator than its weights hold (ngf =
    1e6 beside the weights of ngf = 8) before allocating it: the network is first built on the
    meta device, which allocates nothing, and its shapes compared with the file's."""
    import torch

    from .gan import networks
    from .gan.checkpoint import load_checkpoint
    checkpoint = load_checkpoint(path)  # FileNotFoundError / ValueError say what is wrong
    with torch.device('meta'):
        wanted = {k: tuple(v.shape) for k, v in networks.define_G(checkpoint.config)
                  .state_dict().items()}
    held = {k: tuple(v.shape) for k, v in checkpoint.generator_state.items()}
    if wanted != held:
        def size(shapes):
            return sum(math.prod(shape) for shape in shapes.values())
        raise ValueError(f'its config (ngf {checkpoint.config.ngf}, unet_levels '
                         f'{checkpoint.config.unet_levels}) asks for a generator of '
                         f'{size(wanted):,} values; its weights hold {size(held):,} that do not '
                         'fit it (refused before allocating)')


def load_gan(path: Path, device: str = 'cpu', threads: int | None = None,
             overrides: dict | None = None) -> Loaded:
    import torch

    from .gan.translate import Translator
    if threads:
        torch.set_num_threads(threads)  # more only pays on an idle machine (train --threads)
    check_generator_fits(path)
    try:
        model = Translator.load(path, device=device, overrides=overrides)
    except RuntimeError as error:   # torch: no such device
        raise ValueError(f'{path}: {str(error) or type(error).__name__}') from None
    config = model.config
    rate, window, step = config.sample_rate_hz, config.window, config.translate_window_step

    def check(motion) -> None:
        check_samples(motion, rate)
        windows = max(1, (int(motion.duration * rate) - window) // step + 2)
        if windows * window * len(AXES) > MAX_WINDOW_VALUES:
            raise ValueError(f'motion of {motion.duration:.1f} s would be cut into {windows:,} '
                             f'windows of {window} samples (model translate_window_step {step}): '
                             f'more than {MAX_WINDOW_VALUES:,} values')
    return Loaded('gan', model, Path(path), model.sha256, rate, model.min_duration_s, window,
                  check)


GAN = register_translator(TranslatorKind(
    'gan', 'a safetensors checkpoint from `mo2mo train`', _is_safetensors, load_gan))

_EXPERT_HAND_FORMAT = re.compile(rb'"format"\s*:\s*"mo2mo_ros\.expert_hand/')
#: [s] the shortest input the expert hand takes: a stroke and the air around it
EXPERT_HAND_MIN_S = 0.2


def load_expert_hand(path: Path, **options) -> Loaded:
    from .expert_hand import ExpertHand
    hand = ExpertHand.load(path)
    hand.path = Path(path)
    rate = hand.rate_hz
    return Loaded('expert_hand', hand, Path(path), '', rate, EXPERT_HAND_MIN_S,
                  max(1, int(round(rate))), lambda motion: check_samples(motion, rate))


def fit_expert_hand(experts, non_experts, output_dir, rate_hz: float = 100.0) -> Path:
    """ExpertHand fitted on recorded training trials, saved as output_dir/expert_hand.json."""
    from .expert_hand import ExpertHand
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    return ExpertHand.fit(experts, non_experts, rate_hz).save(output_dir / EXPERT_HAND_FILE)


#: the file name `mo2mo train --translator expert_hand` and `transfer` save the expert hand as
EXPERT_HAND_FILE = 'expert_hand.json'
EXPERT_HAND = register_translator(TranslatorKind(
    'expert_hand', 'a JSON file from `mo2mo train --translator expert_hand` or `transfer`',
    lambda head: head.lstrip()[:1] == b'{' and bool(_EXPERT_HAND_FORMAT.search(head)),
    load_expert_hand, fit_expert_hand))
