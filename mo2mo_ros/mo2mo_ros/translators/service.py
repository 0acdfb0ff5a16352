"""A translation request, ROS-free: a recorded bag in, a translated bag out (what the translator
node's ~/translate does between the request and the response; nodes/translator.py wires it).

    result = translate_bag(Request(input_bag, output_bag, topic), loaded, output_dir, Limits())

Every bad request raises RequestError (a ValueError) saying what was wrong, and leaves nothing
behind: output bags are confined to output_dir (a path that escapes it, a name with a control
character and a path inside an existing bag's folder are refused), and a failed write removes
what it made. A request is bounded in time and memory by what is read, never by what
metadata.yaml claims: a bag whose files on disk exceed max_input_size [MB] is refused before it
is read; while it is read, a motion whose stamps span more than max_duration [s] or with more
than max_messages messages on the topic is refused at that message (bags.read_motion streams and
stops there); the translator's own check (Loaded.check) bounds its work. The per-axis DTW summary
is computed as the evaluation tables are, on both motions resampled to the translator's rate,
within a Sakoe-Chiba band about the diagonals (Loaded.band): O(N * band), seconds for a
10-minute recording.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import threading
from typing import Callable
import unicodedata

from ..bags import METADATA_FILE, read_labels, read_metadata, read_motion, write_motion
from ..core.motion import Motion
from ..core.names import AXES, GENERATED
from ..evaluation.dtw import axis_distance
from .base import Loaded


class RequestError(ValueError):
    """A request the service refuses; the message goes back to the caller."""


@dataclass(frozen=True)
class Limits:
    """What one request may read (the translator node's live parameters)."""
    max_duration: float = 600.0         # [s] of stamps on the topic
    max_messages: int = 1_200_000       # on the topic
    max_input_size: float = 1000.0      # [MB] of MCAP files on disk


@dataclass
class Result:
    output_bag: Path
    samples: int
    #: per axis (AXES): input_min, input_max, output_min, output_max, dtw_to_input
    summary: list = field(default_factory=list)
    message: str = ''


def confined_output_path(output_dir: Path, requested: str) -> Path:
    """Resolve `requested` under output_dir; refuse empty names, control characters (a newline),
    escapes, existing paths and paths inside an existing bag's folder."""
    if not requested:
        raise RequestError('output_bag is empty')
    control = [c for c in requested if unicodedata.category(c).startswith('C')]
    if control:
        raise RequestError(
            f'output_bag {requested!r} holds the control character(s) {"".join(control)!r}: '
            'name a folder with printable characters')
    root = output_dir.resolve()
    candidate = Path(requested)
    path = (candidate if candidate.is_absolute() else root / candidate).resolve()
    if path == root or root not in path.parents:
        raise RequestError(f'output_bag {requested!r} is outside the allowed directory {root}')
    if path.exists():
        raise RequestError(f'output_bag {path} exists already: refusing to overwrite')
    bag = next((folder for folder in path.parents if (folder / METADATA_FILE).is_file()), None)
    if bag is not None:
        raise RequestError(f'output_bag {requested!r} is inside the bag {bag}: a bag is never '
                           "written into another bag's folder")
    return path


def input_size_mb(bag_path) -> float:
    """[MB] the MCAP files of a bag folder as they are on disk (not as metadata.yaml lists them;
    not the originals bag recover keeps beside them, `<name>.orig`)."""
    folder = Path(bag_path)
    if not folder.is_dir():
        return 0.0  # read_metadata says what it is
    total = 0
    for entry in os.scandir(folder):
        try:
            if entry.name.endswith('.mcap') and entry.is_file():
                total += entry.stat().st_size
        except OSError:
            continue
    return total / 1e6


def axis_summaries(before: Motion, after: Motion, rate_hz: float, band: int) -> list[dict]:
    """Per axis: the ranges (as recorded) and the DTW distance at `rate_hz` within a
    `band`-sample Sakoe-Chiba window: bounded work for any length."""
    full_before, full_after = before.channels(), after.channels()
    at_rate_before = before.resampled(rate_hz).channels() if len(before) > 1 else full_before
    at_rate_after = after.resampled(rate_hz).channels() if len(after) > 1 else full_after
    return [dict(axis=axis, input_min=float(full_before[:, i].min()),
                 input_max=float(full_before[:, i].max()),
                 output_min=float(full_after[:, i].min()),
                 output_max=float(full_after[:, i].max()),
                 dtw_to_input=axis_distance(at_rate_after[:, i], at_rate_before[:, i],
                                            window=max(1, int(band))))
            for i, axis in enumerate(AXES)]


def translate_bag(input_bag: str, output_bag: str, model: Loaded, output_dir: Path, topic: str,
                  limits: Limits, check_open: Callable[[], None] = lambda: None,
                  writing: threading.Event | None = None) -> Result:
    """One request: `input_bag`'s motion on `topic` translated by `model` into output_dir /
    `output_bag`. check_open() is called between the steps (it raises to stop the request:
    nothing is written then); `writing` is set while the output is written."""
    output = confined_output_path(output_dir, output_bag)
    recorded = read_metadata(input_bag).get('duration')  # BagError says what is wrong
    recorded_ns = recorded.get('nanoseconds') if isinstance(recorded, dict) else None
    if isinstance(recorded_ns, int) and recorded_ns > limits.max_duration * 1e9:
        raise RequestError(  # before reading it all, when metadata.yaml says so
            f'bag of {recorded_ns * 1e-9:.1f} s is longer than max_duration '
            f'({limits.max_duration:g} s): cut it, or raise the parameter')
    size = input_size_mb(input_bag)
    if size > limits.max_input_size:
        raise RequestError(f'bag {input_bag} is {size:,.1f} MB on disk, more than max_input_size '
                           f'({limits.max_input_size:g} MB): refused before reading it; cut it, '
                           'or raise the parameter')
    # streamed and refused at the first message beyond a bound, whatever metadata.yaml says
    motion = read_motion(input_bag, topic=topic, max_duration=limits.max_duration,
                         max_messages=limits.max_messages)
    check_open()
    source_labels = read_labels(input_bag)
    if not motion.is_finite():
        raise RequestError(f'{input_bag} holds NaN or inf samples on {topic}')
    if motion.duration < model.min_duration_s:
        least = 'one model window' if model.kind == 'gan' else f'the {model.kind} takes'
        raise RequestError(f'motion of {motion.duration:.2f} s is shorter than {least} '
                           f'({model.min_duration_s:.2f} s)')
    model.check(motion)   # ValueError: more work than a request may take
    translated = model.translate(motion)
    check_open()
    if not translated.is_finite():
        raise RequestError(f'model {model.path.name} produced NaN or inf samples from '
                           f'{input_bag}: nothing written')
    summary = axis_summaries(motion, translated, model.rate_hz, model.band)
    custom = {'skill': GENERATED,
              'task': str(source_labels.get('task', '')),
              'source_bag': str(Path(input_bag).resolve()),
              'source_skill': str(source_labels.get('skill', '')),
              'model': str(model.path),
              'translator': model.kind,
              'model_sha256': model.sha256}
    if writing is not None:
        writing.set()
    try:
        check_open()
        # on the source's timeline, in its frame; a failed write (a full disk) removes what it
        # made, the folders above the bag included, so that a retry may use the name
        write_motion(output, translated, topic=topic, custom_data=custom,
                     start_time_ns=motion.labels['start_time_ns'],
                     frame_id=motion.labels['frame_id'] or None)
    finally:
        if writing is not None:
            writing.clear()
    return Result(output, len(translated), summary,
                  f'translated {motion.duration:.2f} s ({len(translated)} samples) with '
                  f'{model.path.name} into {output}')
