"""The translators' seam: `MotionTranslator` (what translates) and the registry of translator
files (what loads one by what its file is), as pix2pix's ``define_G`` picks a network by name.

    from mo2mo_ros.translators import load_translator
    loaded = load_translator('output/transfer/expert_hand.json')   # or a GAN checkpoint
    expert_like = loaded.translator.translate(motion)

A kind is one `TranslatorKind` registered with `register_translator`: its name, how its file is
recognised (from the file's first bytes: data, never code), and how it is loaded into a `Loaded`
(the translator with what a service needs around it: the file's SHA-256, the rate a result is
compared at, the shortest input it takes and a check that bounds a request's work), and how
`mo2mo train --translator NAME` fits one on recorded bags. Adding a translator is one module with
its class and one registration (test_translators.py adds one; the translator node serves it).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol, runtime_checkable

from ..core.motion import Motion
from ..core.paths import file_sha256, not_a_regular_file

#: [B] how much of a file its kind is recognised from
HEAD_BYTES = 4096


@runtime_checkable
class MotionTranslator(Protocol):
    """``translate(motion) -> Motion``, a non-expert motion in, an expert-like one out.

    Everything that translates implements it, so transfer, evaluate and the benches take any of
    them side by side: the GAN (gan.translate.Translator, its generator chosen by name in
    config/gan.yaml), the expert hand (translators.expert_hand), the no-model reference that
    copies the nearest training expert (translators.nearest_expert), the upper reference (a GAN
    trained on the character itself) and bench_transfer's oracles."""

    def translate(self, motion: Motion) -> Motion:
        """The expert-like version of `motion`, starting at its first stamp: on the input's
        timeline with its time stamps, or on the expert's (labels['timeline'] 'expert') at its
        sample rate and as long as an expert would take."""


@dataclass
class Loaded:
    """A translator loaded from its file, with what a service needs to bound and label a
    request."""
    kind: str
    translator: MotionTranslator
    path: Path
    sha256: str
    rate_hz: float                  # [Hz] the rate its input and output are compared at
    min_duration_s: float           # [s] the shortest input it translates
    band: int                       # [samples at rate_hz] DTW band of a result's summary
    #: raises ValueError when translating this motion would take more than a request may
    check: Callable[[Motion], None] = field(default=lambda motion: None)

    def translate(self, motion: Motion) -> Motion:
        return self.translator.translate(motion)


@dataclass(frozen=True)
class TranslatorKind:
    name: str
    #: what makes such a file, for the error that names the kinds known
    made_by: str
    #: True if a file starting with these bytes is of this kind
    recognises: Callable[[bytes], bool]
    #: (path, options) -> Loaded; options: device, threads (what a kind does not use it ignores)
    load: Callable[..., Loaded]
    #: (experts, non_experts, output_dir, rate_hz) -> the file written, for `mo2mo train
    #: --translator NAME`; None: trained otherwise (the GAN: its own options, gan.trainer)
    fit: Callable[..., Path] | None = None


TRANSLATORS: dict[str, TranslatorKind] = {}

#: The kind a user gets without naming one: what `mo2mo train` fits and `transfer` judges unless
#: --translator says otherwise (issue 28 item 3: the expert hand closes more of the gap than the
#: paper's GAN on thirty held-out characters through the graph; the paper's setup is
#: --translator gan)
DEFAULT_TRANSLATOR = 'expert_hand'


def register_translator(kind: TranslatorKind) -> TranslatorKind:
    if kind.name in TRANSLATORS:
        raise ValueError(f'translator kind {kind.name!r} is registered already')
    TRANSLATORS[kind.name] = kind
    return kind


def _known() -> str:
    return '; '.join(f'{k.name} ({k.made_by})' for k in TRANSLATORS.values())


def kind_of(path) -> TranslatorKind:
    """The registered kind whose file `path` is; ValueError naming the file and the kinds known
    if it is none (or not a regular file: /dev/zero reads forever, a named pipe blocks)."""
    path = Path(path)
    what = not_a_regular_file(path)
    if what is not None:
        raise ValueError(f'{path} is {what}, not a translator file')
    try:
        with open(path, 'rb') as stream:
            head = stream.read(HEAD_BYTES)
    except FileNotFoundError:
        raise FileNotFoundError(f'no translator file at {path}') from None
    except OSError as error:
        raise ValueError(f'{path}: cannot read it ({error.strerror})') from None
    for kind in TRANSLATORS.values():
        if kind.recognises(head):
            return kind
    raise ValueError(f'{path} is no translator file this package knows; the kinds: {_known()}')


def load_translator(path, kind: str | None = None, **options) -> Loaded:
    """The translator saved at `path`, its kind recognised from the file (or named: `kind`).
    FileNotFoundError (no file) or ValueError (not such a file, torn, unknown kind) saying which
    file and why."""
    if kind is None:
        chosen = kind_of(path)
    elif kind in TRANSLATORS:
        chosen = TRANSLATORS[kind]
    else:
        raise ValueError(f'unknown translator kind {kind!r}; the kinds: {_known()}')
    loaded = chosen.load(Path(path), **options)
    loaded.sha256 = loaded.sha256 or file_sha256(path)
    return loaded
