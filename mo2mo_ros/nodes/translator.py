"""translator: the GAN motion translation service.

Service ~/translate (mo2mo_msgs/Translate): a recorded non-expert bag in, a bag out holding the
translated leader trajectory on the same topic and message type (mo2mo_msgs/RobotState on
/motion/leader) that the controller's ~/replay action consumes, so it replays with no conversion.
The output bag's custom metadata names the source bag and the model's SHA-256.

Every bad request is answered with success=false and a message saying what was wrong; the node
keeps serving (a last-resort catch logs the traceback of anything unforeseen). Output bags are
confined to output_dir: a path that escapes it is refused, and a failed request leaves no output
behind, so that it can be retried under the same name. A request is bounded: motions longer than
`max_duration` [s] are refused, and the per-axis DTW summary (dtw_to_input) is computed as the
evaluation tables are, on both motions resampled to the model's rate, within a Sakoe-Chiba band of
one model window (the translation keeps the input's time stamps, so it never warps further):
O(N * window) instead of O(N^2), seconds for a 10-minute recording.

Parameters are described and checked at start (parameters() below): a device other than cpu,
cuda or cuda:<index> (or a CUDA device the machine lacks), max_duration <= 0 or threads < 1 stop
the node with a message naming the parameter. output_dir, topic and max_duration may be set
while running; model, device and threads are read-only.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
import shutil
import threading
import traceback

from rclpy.node import Node
import torch

from mo2mo_msgs.msg import AxisSummary
from mo2mo_msgs.srv import Translate
from mo2mo_ros.core.bag_io import read_labels, read_metadata, read_motion, write_motion
from mo2mo_ros.core.dtw import axis_distance
from mo2mo_ros.core.gan import networks
from mo2mo_ros.core.gan.checkpoint import load_checkpoint
from mo2mo_ros.core.gan.translate import Translator
from mo2mo_ros.core.motion import AXES, Motion
from mo2mo_ros.nodes.common import run_node
from mo2mo_ros.nodes.params import Param, declare_parameters

#: Most samples at the model's rate one request may translate (a checkpoint asking for 1 MHz).
MAX_MODEL_SAMPLES = 2_000_000
#: Most values in the generator's input windows of one request (800 MB as float64).
MAX_WINDOW_VALUES = 100_000_000


class TranslationRequestError(ValueError):
    """A request the service refuses; the message goes back to the caller."""


def confined_output_path(output_dir: Path, requested: str) -> Path:
    """Resolve `requested` under output_dir; refuse empty names, escapes and existing paths."""
    if not requested:
        raise TranslationRequestError('output_bag is empty')
    root = output_dir.resolve()
    candidate = Path(requested)
    path = (candidate if candidate.is_absolute() else root / candidate).resolve()
    if path == root or root not in path.parents:
        raise TranslationRequestError(
            f'output_bag {requested!r} is outside the allowed directory {root}')
    if path.exists():
        raise TranslationRequestError(f'output_bag {path} exists already: refusing to overwrite')
    return path


def check_generator_fits(path) -> None:
    """Refuse a checkpoint whose config asks for another generator than its weights hold (ngf =
    1e6 beside the weights of ngf = 8) before allocating it: the network is first built on the
    meta device, which allocates nothing, and its shapes compared with the file's."""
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


def axis_summaries(before: Motion, after: Motion, rate_hz: float,
                   band: int) -> list[AxisSummary]:
    """Per-axis ranges (as recorded) and DTW distances at `rate_hz` within a `band`-sample
    Sakoe-Chiba window: bounded work for any length."""
    full_before, full_after = before.channels(), after.channels()
    at_rate_before = before.resampled(rate_hz).channels() if len(before) > 1 else full_before
    at_rate_after = after.resampled(rate_hz).channels() if len(after) > 1 else full_after
    return [AxisSummary(axis=axis, input_min=float(full_before[:, i].min()),
                        input_max=float(full_before[:, i].max()),
                        output_min=float(full_after[:, i].min()),
                        output_max=float(full_after[:, i].max()),
                        dtw_to_input=axis_distance(at_rate_after[:, i], at_rate_before[:, i],
                                                   window=max(1, int(band))))
            for i, axis in enumerate(AXES)]


def _device_check(device: str) -> str | None:
    """A CUDA device must be there: a translator whose every request would fail is a broken node."""
    if not device.startswith('cuda'):
        return None
    if not torch.cuda.is_available():
        return 'CUDA is not available on this machine (use cpu)'
    index = int(device.partition(':')[2] or 0)
    if index >= torch.cuda.device_count():
        return f'this machine has {torch.cuda.device_count()} CUDA device(s)'
    return None


def parameters() -> list[Param]:
    return [
        Param('model', '', "safetensors checkpoint from `train`, loaded at start; '' = requests "
              'name one'),
        Param('output_dir', os.environ.get('MO2MO_OUTPUT_DIR', 'output') + '/translations',
              'translated bags are confined to this folder (MO2MO_OUTPUT_DIR sets the default)',
              live=True),
        Param('topic', '/motion/leader', 'leader trajectory topic read and written', pattern=r'/\S*',
              live=True),
        Param('device', 'cpu', 'torch device of the model', pattern=r'cpu|cuda(:[0-9]+)?',
              allowed_note='cpu, cuda or cuda:<index>', check=_device_check),
        Param('max_duration', 3600.0, 'longer recordings are refused before they are read', 's',
              low=0.0, low_open=True, live=True),
        Param('threads', 1, 'torch CPU threads (2 ran 7-9x slower on a busy 2-core machine)',
              'threads', low=1),
    ]


class TranslatorNode(Node):

    def __init__(self, **kwargs):
        super().__init__('translator', **kwargs)
        self.lock = threading.Lock()  # one translation at a time: the model is not re-entrant
        values = declare_parameters(self, parameters(), apply={
            'output_dir': lambda node, value: setattr(node, 'output_dir',
                                                      Path(value).expanduser().resolve()),
            'topic': 'topic', 'max_duration': 'max_duration'}, lock=self.lock)
        model = values['model']
        self.topic = values['topic']
        self.device = values['device']
        self.max_duration = values['max_duration']  # [s]
        torch.set_num_threads(values['threads'])  # more only pays on an idle machine (train --threads)
        self.output_dir = Path(values['output_dir']).expanduser().resolve()
        self.models: dict[str, Translator] = {}
        self.default_model = None
        if model:
            # A model named at start must load: a translator without its model is a broken node.
            self.default_model = self.load_model(model)
            self.get_logger().info(f'model {model} (sha256 {self.default_model.sha256[:12]}), '
                                   f'window {self.default_model.config.window} samples')
        else:
            self.get_logger().warning('no model parameter: every request must name a model')
        self.create_service(Translate, '~/translate', self.on_translate)
        self.get_logger().info(f'translator ready; outputs under {self.output_dir}')

    def load_model(self, path: str) -> Translator:
        given = Path(path).expanduser()
        key = str(given.resolve())
        if key not in self.models:
            if given.is_dir():
                raise TranslationRequestError(f'model {path!r} is a folder, not a checkpoint file')
            if not given.exists():
                raise TranslationRequestError(f'model {path!r} does not exist')
            try:
                check_generator_fits(key)
                self.models[key] = Translator.load(key, device=self.device)
            except FileNotFoundError:
                raise TranslationRequestError(f'model {path!r} does not exist') from None
            except (ValueError, RuntimeError, MemoryError) as error:  # torch: no such device
                raise TranslationRequestError(
                    f'model {path!r} is not usable: {str(error) or type(error).__name__}') from None
        return self.models[key]

    def on_translate(self, request, response):
        with self.lock:
            try:
                self.translate(request, response)
                response.success = True
            except (TranslationRequestError, ValueError, OSError) as error:
                self.refuse(response, str(error))
                self.get_logger().error(f'translate refused: {error}')
            except Exception as error:  # noqa: BLE001 - last resort: no request kills the node
                self.refuse(response, f'translate failed: {type(error).__name__}: '
                                      f'{str(error) or "no details"} (a bug: please report it)')
                self.get_logger().error(f'{response.message}\n{traceback.format_exc()}')
        return response

    @staticmethod
    def refuse(response, message: str) -> None:
        response.success = False
        response.message = message
        response.output_bag = ''
        response.num_samples = 0
        response.summary = []

    def translate(self, request, response) -> None:
        model = self.load_model(request.model) if request.model else self.default_model
        if model is None:
            raise TranslationRequestError('no model: set the model parameter or name one in the request')
        output = confined_output_path(self.output_dir, request.output_bag)
        recorded = read_metadata(request.input_bag).get('duration')  # BagError says what is wrong
        recorded_ns = recorded.get('nanoseconds') if isinstance(recorded, dict) else None
        if isinstance(recorded_ns, int) and recorded_ns > self.max_duration * 1e9:
            raise TranslationRequestError(  # before reading it all
                f'bag of {recorded_ns * 1e-9:.1f} s is longer than max_duration '
                f'({self.max_duration:g} s): cut it, or raise the parameter')
        motion = read_motion(request.input_bag, topic=self.topic)
        source_labels = read_labels(request.input_bag)
        if not motion.is_finite():
            raise TranslationRequestError(f'{request.input_bag} holds NaN or inf samples on {self.topic}')
        if motion.duration < model.min_duration_s:
            raise TranslationRequestError(
                f'motion of {motion.duration:.2f} s is shorter than one model window '
                f'({model.min_duration_s:.2f} s)')
        if motion.duration > self.max_duration:
            raise TranslationRequestError(
                f'motion of {motion.duration:.1f} s is longer than max_duration '
                f'({self.max_duration:g} s): cut it, or raise the parameter')
        rate = model.config.sample_rate_hz
        if motion.duration * rate > MAX_MODEL_SAMPLES:
            raise TranslationRequestError(
                f'motion of {motion.duration:.1f} s at the model rate of {rate:g} Hz is more than '
                f'{MAX_MODEL_SAMPLES:,} samples')
        window, step = model.config.window, model.config.translate_window_step
        windows = max(1, (int(motion.duration * rate) - window) // step + 2)
        if windows * window * len(AXES) > MAX_WINDOW_VALUES:
            raise TranslationRequestError(
                f'motion of {motion.duration:.1f} s would be cut into {windows:,} windows of '
                f'{window} samples (model translate_window_step {step}): more than '
                f'{MAX_WINDOW_VALUES:,} values')
        translated = model.translate(motion)
        if not translated.is_finite():
            raise TranslationRequestError(f'model {model.path.name} produced NaN or inf samples '
                                          f'from {request.input_bag}: nothing written')
        summary = axis_summaries(motion, translated, rate, model.config.window)
        custom = {'skill': 'generated',
                  'task': str(source_labels.get('task', '')),
                  'source_bag': str(Path(request.input_bag).resolve()),
                  'source_skill': str(source_labels.get('skill', '')),
                  'model': str(model.path),
                  'model_sha256': model.sha256}
        output.parent.mkdir(parents=True, exist_ok=True)
        try:
            # on the source's timeline, in its frame
            write_motion(output, translated, topic=self.topic, custom_data=custom,
                         start_time_ns=motion.labels['start_time_ns'],
                         frame_id=motion.labels['frame_id'] or None)
        except FileExistsError:
            raise  # someone else's: never removed
        except BaseException:  # after its checks: the folder, if any, is ours, half written
            shutil.rmtree(output, ignore_errors=True)  # (a full disk): a retry may use the name
            raise

        response.summary = summary
        response.output_bag = str(output)
        response.num_samples = len(translated)
        response.message = (f'translated {motion.duration:.2f} s ({len(translated)} samples) '
                            f'with {model.path.name} into {output}')
        self.get_logger().info(response.message)


def main(args=None):
    run_node(TranslatorNode, args)


if __name__ == '__main__':
    main()
