"""translator: the GAN motion translation service.

Service ~/translate (mo2mo_msgs/Translate): a recorded non-expert bag in, a bag out holding the
translated leader trajectory on the same topic and message type (mo2mo_msgs/RobotState on
/motion/leader) that the controller's ~/replay action consumes, so it replays with no conversion.
The output bag's custom metadata names the source bag and the model's SHA-256.

Every bad request is answered with success=false and a message saying what was wrong; the node
keeps serving. Output bags are confined to output_dir: a path that escapes it is refused.
"""
from __future__ import annotations

import os
from pathlib import Path
import threading

from rclpy.node import Node

from mo2mo_msgs.msg import AxisSummary
from mo2mo_msgs.srv import Translate
from mo2mo_ros.core.bag_io import read_labels, read_motion, write_motion
from mo2mo_ros.core.dtw import axis_distance
from mo2mo_ros.core.gan.translate import Translator
from mo2mo_ros.core.motion import AXES
from mo2mo_ros.nodes.common import run_node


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


class TranslatorNode(Node):

    def __init__(self, **kwargs):
        super().__init__('translator', **kwargs)
        model = self.declare_parameter('model', '').value
        output_dir = self.declare_parameter(
            'output_dir', os.environ.get('MO2MO_OUTPUT_DIR', 'output') + '/translations').value
        self.topic = self.declare_parameter('topic', '/motion/leader').value
        self.device = self.declare_parameter('device', 'cpu').value
        self.output_dir = Path(output_dir).expanduser().resolve()
        self.lock = threading.Lock()  # one translation at a time: the model is not re-entrant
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
        key = str(Path(path).expanduser().resolve())
        if key not in self.models:
            try:
                self.models[key] = Translator.load(key, device=self.device)
            except FileNotFoundError:
                raise TranslationRequestError(f'model {path!r} does not exist') from None
            except ValueError as error:
                raise TranslationRequestError(f'model {path!r} is not usable: {error}') from None
        return self.models[key]

    def on_translate(self, request, response):
        with self.lock:
            try:
                self.translate(request, response)
                response.success = True
            except (TranslationRequestError, ValueError, OSError) as error:
                response.success = False
                response.message = str(error)
                response.output_bag = ''
                response.summary = []
                self.get_logger().error(f'translate refused: {error}')
        return response

    def translate(self, request, response) -> None:
        model = self.load_model(request.model) if request.model else self.default_model
        if model is None:
            raise TranslationRequestError('no model: set the model parameter or name one in the request')
        output = confined_output_path(self.output_dir, request.output_bag)
        motion = read_motion(request.input_bag, topic=self.topic)  # BagError says what is wrong
        if not motion.is_finite():
            raise TranslationRequestError(f'{request.input_bag} holds NaN or inf samples on {self.topic}')
        if motion.duration < model.min_duration_s:
            raise TranslationRequestError(
                f'motion of {motion.duration:.2f} s is shorter than one model window '
                f'({model.min_duration_s:.2f} s)')
        translated = model.translate(motion)
        source_labels = read_labels(request.input_bag)
        custom = {'skill': 'generated',
                  'task': str(source_labels.get('task', '')),
                  'source_bag': str(Path(request.input_bag).resolve()),
                  'source_skill': str(source_labels.get('skill', '')),
                  'model': str(model.path),
                  'model_sha256': model.sha256}
        output.parent.mkdir(parents=True, exist_ok=True)
        write_motion(output, translated, topic=self.topic, custom_data=custom)

        before, after = motion.channels(), translated.channels()
        response.summary = [
            AxisSummary(axis=axis, input_min=float(before[:, i].min()),
                        input_max=float(before[:, i].max()), output_min=float(after[:, i].min()),
                        output_max=float(after[:, i].max()),
                        dtw_to_input=float(axis_distance(after[:, i], before[:, i])))
            for i, axis in enumerate(AXES)]
        response.output_bag = str(output)
        response.num_samples = len(translated)
        response.message = (f'translated {motion.duration:.2f} s ({len(translated)} samples) '
                            f'with {model.path.name} into {output}')
        self.get_logger().info(response.message)


def main(args=None):
    run_node(TranslatorNode, args)


if __name__ == '__main__':
    main()
