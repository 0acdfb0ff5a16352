"""translator: the motion translation service.

It serves any translator file the package knows (translators.load_translator: a GAN checkpoint
from `mo2mo train`, an expert hand's JSON from `mo2mo train --translator expert_hand` or
`transfer`), recognised from the file itself.

Service ~/translate (mo2mo_msgs/Translate): a recorded non-expert bag in, a bag out holding the
translated leader trajectory on the same topic and message type (mo2mo_msgs/RobotState on
/motion/leader) that the controller's ~/replay action consumes, so it replays with no conversion.
The output bag's custom metadata names the source bag and the model's SHA-256.

Every bad request is answered with success=false and a message saying what was wrong; the node
keeps serving (a last-resort catch logs the traceback of anything unforeseen). What a request
does, and what it refuses (an output outside output_dir, a bag beyond the limits, a translator
beyond its bounds), is translators/service.py's, ROS-free; this node declares the parameters,
loads the models (a model that is not a regular file, /dev/zero or a pipe, is said to be what
it is) and wires the service to it. The limits (`max_duration` [s], `max_messages`,
`max_input_size` [MB]) each have a hard ceiling in its descriptor (MAX_DURATION_CEILING,
MAX_MESSAGES_CEILING, MAX_INPUT_SIZE_CEILING below): a live set beyond it is refused. torch is
imported only when a GAN checkpoint is loaded.

One translation at a time, in a worker thread: the service callback is a coroutine that awaits
it, so the node's executor goes on answering meanwhile (parameter services, and a second
~/translate, which is refused at once with 'busy: ...' rather than queued behind the first for
minutes). The limits are those set when the request arrived. The node runs on rclpy's
SingleThreadedExecutor (as in the tests' harness): the EventsExecutor of the other nodes sends a
service callback's return value as it is, so it cannot await a coroutine (rclpy 7.1: TypeError in
send_response, the request never answered).

Parameters are described and checked at start (parameters() below): a device other than cpu,
cuda or cuda:<index> (or a CUDA device the machine lacks), a limit out of its range or threads
< 1 stop the node with a message naming the parameter. output_dir, topic and the three limits
may be set while running; model, device and threads are read-only.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
import threading
import time
import traceback

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from mo2mo_msgs.msg import AxisSummary
from mo2mo_msgs.srv import Translate
from mo2mo_ros.core.names import LEADER, motion_topic
from mo2mo_ros.core.paths import not_a_regular_file
from mo2mo_ros.translators import Loaded, load_translator
from mo2mo_ros.translators.service import Limits, RequestError as TranslationRequestError
from mo2mo_ros.translators.service import translate_bag
from mo2mo_ros.nodes.common import run_node, wait_for_condition
from mo2mo_ros.nodes.params import TOPIC_NAME, Param, bag_topic, declare_parameters

#: [s] ceiling of max_duration: 30 minutes, three times the longest lesson the tests translate
#: (10 minutes at 1 kHz: ~15 s and ~0.4 GB here); a 1-hour bag took 328 s and 2.7 GB.
MAX_DURATION_CEILING = 1800.0
#: ceiling of max_messages: reading costs ~0.6 kB and ~30-60 us a message on this 2-core machine,
#: so 2 million is ~1.2 GB and 1-2 minutes, whatever the stamps say (a flood of equal stamps).
MAX_MESSAGES_CEILING = 2_000_000
#: [MB] ceiling of max_input_size: every topic of a bag is read to find the motion's messages
#: (~0.05 s per MB of other topics here), so 4000 MB is a few minutes at most.
MAX_INPUT_SIZE_CEILING = 4000.0
#: [s] how often the awaiting service callback looks whether the worker is done.
WORKER_POLL_S = 0.02


def axis_messages(summary: list[dict]) -> list[AxisSummary]:
    return [AxisSummary(**entry) for entry in summary]


def _device_check(device: str) -> str | None:
    """A CUDA device must be there: a translator whose every request would fail is a broken node."""
    if not device.startswith('cuda'):
        return None
    import torch  # only a CUDA device asks for it
    if not torch.cuda.is_available():
        return 'CUDA is not available on this machine (use cpu)'
    index = int(device.partition(':')[2] or 0)
    if index >= torch.cuda.device_count():
        return f'this machine has {torch.cuda.device_count()} CUDA device(s)'
    return None


def parameters() -> list[Param]:
    return [
        Param('model', '', "translator file loaded at start: a GAN checkpoint (safetensors, "
              "`mo2mo train`) or an expert hand (JSON, `mo2mo train --translator expert_hand`); "
              "'' = requests name one"),
        Param('output_dir', os.environ.get('MO2MO_OUTPUT_DIR', 'output') + '/translations',
              'translated bags are confined to this folder (MO2MO_OUTPUT_DIR sets the default)',
              live=True),
        Param('topic', motion_topic(LEADER), "leader trajectory topic read and written; "
              "relative: in the translator's namespace", pattern=TOPIC_NAME, live=True),
        Param('device', 'cpu', 'torch device of a GAN model', pattern=r'cpu|cuda(:[0-9]+)?',
              allowed_note='cpu, cuda or cuda:<index>', check=_device_check),
        Param('max_duration', 600.0, 'a recording whose stamps span longer is refused as it is '
              "read (judged on the stamps read, not metadata.yaml's claim); hard ceiling "
              f'{MAX_DURATION_CEILING:g} s', 's', low=0.0, low_open=True,
              high=MAX_DURATION_CEILING, live=True,
              allowed_note='the ceiling bounds one request: 30 min at 1 kHz is ~1 GB and minutes '
              'here'),
        Param('max_messages', 1_200_000, 'a recording with more messages on topic is refused as '
              'it is read: bounds the memory of a request (~0.6 kB a message); hard ceiling '
              f'{MAX_MESSAGES_CEILING:,}', 'messages', low=1, high=MAX_MESSAGES_CEILING, live=True,
              allowed_note='10 min at 2 kHz by default; the ceiling is ~1.2 GB'),
        Param('max_input_size', 1000.0, 'a bag whose files on disk are larger is refused before '
              'it is read: bounds the time of a request (every topic of a bag is read); hard '
              f'ceiling {MAX_INPUT_SIZE_CEILING:g} MB', 'MB', low=0.0, low_open=True,
              high=MAX_INPUT_SIZE_CEILING, live=True,
              allowed_note='a 10-minute recording of every topic at 1 kHz is ~0.5 GB'),
        Param('threads', 1, "a GAN's torch CPU threads (2 ran 7-9x slower on a busy 2-core "
              'machine)',
              'threads', low=1),
    ]


class TranslatorNode(Node):

    def __init__(self, **kwargs):
        super().__init__('translator', **kwargs)
        self.lock = threading.Lock()  # the live parameters, read once per request
        values = declare_parameters(self, parameters(), apply={
            'output_dir': lambda node, value: setattr(node, 'output_dir',
                                                      Path(value).expanduser().resolve()),
            'topic': 'topic', 'max_duration': 'max_duration', 'max_messages': 'max_messages',
            'max_input_size': 'max_input_size'}, lock=self.lock)
        model = values['model']
        self.topic = values['topic']
        self.device = values['device']
        self.max_duration = values['max_duration']      # [s]
        self.max_messages = values['max_messages']      # on topic
        self.max_input_size = values['max_input_size']  # [MB] on disk
        # one translation at a time (the model is not re-entrant), in self.worker, which holds
        # self.busy from its start to its end
        self.busy = threading.Lock()
        self.worker: threading.Thread | None = None
        self.working_on = ('', 0.0)  # (input bag, time.monotonic() at its start)
        self.closing = threading.Event()
        self.writing = threading.Event()  # the worker is writing the output bag
        self.threads = values['threads']
        self.output_dir = Path(values['output_dir']).expanduser().resolve()
        self.models: dict[str, Loaded] = {}
        self.default_model = None
        if model:
            # A model named at start must load: a translator without its model is a broken node.
            self.default_model = self.load_model(model)
            self.get_logger().info(f'model {model}: {self.default_model.kind} (sha256 '
                                   f'{self.default_model.sha256[:12]})')
        else:
            self.get_logger().warning('no model parameter: every request must name a model')
        # reentrant: while a request awaits its worker, the default (mutually exclusive) group
        # stays free for the poll timer and the parameter services, and a second request is
        # taken (and refused busy) at once; the SingleThreadedExecutor honours groups
        self.create_service(Translate, '~/translate', self.on_translate,
                            callback_group=ReentrantCallbackGroup())
        self.get_logger().info(f'translator ready; outputs under {self.output_dir}')

    def load_model(self, path: str) -> Loaded:
        given = Path(path).expanduser()
        key = str(given.resolve())
        if key not in self.models:
            if given.is_dir():
                raise TranslationRequestError(f'model {path!r} is a folder, not a translator file')
            kind = not_a_regular_file(given)  # /dev/zero reads forever, a pipe blocks an open
            if kind is not None:
                raise TranslationRequestError(f'model {path!r} is {kind}, not a translator file')
            if not given.exists():
                raise TranslationRequestError(f'model {path!r} does not exist')
            try:
                self.models[key] = load_translator(key, device=self.device, threads=self.threads)
            except FileNotFoundError:
                raise TranslationRequestError(f'model {path!r} does not exist') from None
            except (ValueError, RuntimeError, MemoryError) as error:  # torch: no such device
                raise TranslationRequestError(
                    f'model {path!r} is not usable: {str(error) or type(error).__name__}') from None
        return self.models[key]

    async def on_translate(self, request, response):
        """Run the request in a worker thread and await it, the executor free meanwhile; a
        request while one runs is refused at once."""
        if not self.busy.acquire(blocking=False):
            bag, since = self.working_on
            self.refuse(response, f'busy: translating {bag} (for {time.monotonic() - since:.1f} s); '
                                  'one translation at a time: call again once it has answered')
            self.get_logger().warning(f'translate refused: {response.message}')
            return response
        done = threading.Event()

        def work():
            try:
                self.serve(request, response, limits)
            finally:
                done.set()
                self.busy.release()
        try:
            with self.lock:  # the limits as they are now: a live set applies from the next one
                limits = dict(output_dir=self.output_dir, topic=bag_topic(self, self.topic),
                              limits=Limits(self.max_duration, self.max_messages,
                                            self.max_input_size))
            self.working_on = (request.input_bag, time.monotonic())
            self.worker = threading.Thread(target=work, name='translator-worker', daemon=True)
            self.worker.start()
        except BaseException:
            self.busy.release()  # no worker: nothing runs
            raise
        await wait_for_condition(self, done.is_set, math.inf, WORKER_POLL_S)
        return response

    def serve(self, request, response, limits: dict) -> None:
        """One request, in the worker thread: response filled, success or a refusal."""
        try:
            self.translate(request, response, **limits)
            response.success = True
        except (TranslationRequestError, ValueError, OSError) as error:
            self.refuse(response, str(error))
            self.get_logger().error(f'translate refused: {error}')
        except Exception as error:  # noqa: BLE001 - last resort: no request kills the node
            self.refuse(response, f'translate failed: {type(error).__name__}: '
                                  f'{str(error) or "no details"} (a bug: please report it)')
            self.get_logger().error(f'{response.message}\n{traceback.format_exc()}')

    def check_open(self) -> None:
        """Between the steps of a request: stop if the node is being destroyed."""
        if self.closing.is_set():
            raise TranslationRequestError('the translator is shutting down: nothing written')

    def destroy_node(self):
        """Stop a running request at its next step (it writes nothing then); one that is
        writing its output is waited for, so that no half-written bag is left by the exit."""
        self.closing.set()
        worker = self.worker
        if worker is not None and worker.is_alive():
            worker.join(timeout=10.0)  # reading is bounded by the limits; then it stops
            if self.writing.is_set():
                worker.join()  # bounded too: as many samples as were read
        return super().destroy_node()

    @staticmethod
    def refuse(response, message: str) -> None:
        response.success = False
        response.message = message
        response.output_bag = ''
        response.num_samples = 0
        response.summary = []

    def translate(self, request, response, *, output_dir: Path, topic: str,
                  limits: Limits) -> None:
        model = self.load_model(request.model) if request.model else self.default_model
        if model is None:
            raise TranslationRequestError('no model: set the model parameter or name one in the request')
        result = translate_bag(request.input_bag, request.output_bag, model, output_dir, topic,
                               limits, self.check_open, self.writing)
        response.summary = axis_messages(result.summary)
        response.output_bag = str(result.output_bag)
        response.num_samples = result.samples
        response.message = result.message
        self.get_logger().info(response.message)


def main(args=None):
    # coroutine service callbacks: the SingleThreadedExecutor runs them, the EventsExecutor not
    run_node(TranslatorNode, args, executor_class=SingleThreadedExecutor)


if __name__ == '__main__':
    main()
