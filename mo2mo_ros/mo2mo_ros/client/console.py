"""The operator's console of the graph: the client node that calls its services and actions,
the trials it records, and a progress bar for an action's feedback.

Shared by `mo2mo` (mo2mo_ros/cli), the demo and transfer. Over ROS only: it serves any graph
that offers the same interfaces (a real robot pair's too); namespace: the graph's.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import signal
import threading
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from diagnostic_msgs.msg import KeyValue
from mo2mo_msgs.action import Replay, WriteCharacter
from mo2mo_msgs.srv import SetMode, StartRecording, StopRecording, Translate
from std_srvs.srv import SetBool, Trigger
from mo2mo_ros.client.environment import isolated_ros_environment
from mo2mo_ros.client.graph import log
from mo2mo_ros.client.watch import GraphWatch
from mo2mo_ros.core.bag import bag_is_complete
from mo2mo_ros.core.names import EXPERT, NON_EXPERT
from mo2mo_ros.core.progress import progress_bar


#: The skill label of a counterpart's bag: never read as an expert trial (train and evaluate
#: take bags labelled expert / non-expert), its writer's profile is its `profile` label.
COUNTERPART = 'counterpart'


@dataclass(frozen=True)
class Trial:
    skill: str      # expert | non-expert (the profile writing)
    number: int     # 1-based (a counterpart's: 1 the reference, 2 the floor)
    character: str  # as the operator names it; ASCII (a bag name holds it)
    seed: int = -1  # -1: the protocol's, number (+ 100 for a non-expert: never the same);
    #                 a counterpart's: its jitter seed
    counterpart_of: 'Trial | None' = None   # a counterpart: `skill` writing this trial's task

    def __post_init__(self):
        if self.seed == -1:
            object.__setattr__(self, 'seed', self.number + (0 if self.skill == EXPERT else 100))
        if self.counterpart_of is not None and self.counterpart_of.character != self.character:
            raise ValueError(f'the counterpart of {self.counterpart_of.bag_name} writes its '
                             'character')

    @property
    def bag_name(self) -> str:
        if self.counterpart_of is not None:
            return f'{COUNTERPART}_{self.counterpart_of.bag_name}_{self.number}'
        return f'{self.skill}_{self.character}_{self.number}'

    def labels(self) -> dict:
        """The bag's custom_data besides task and trial: skill, and a counterpart's profile,
        the bag of its trial (counterpart_of), that trial's skill and seed, its jitter seed."""
        if self.counterpart_of is None:
            return {'skill': self.skill}
        return {'skill': COUNTERPART, 'profile': self.skill,
                'counterpart_of': self.counterpart_of.bag_name,
                'task_skill': self.counterpart_of.skill,
                'task_seed': str(self.counterpart_of.seed), 'seed': str(self.seed)}

    def goal(self) -> WriteCharacter.Goal:
        """The operator's ~/write goal that writes this trial."""
        goal = WriteCharacter.Goal(character=self.character, skill=self.skill, seed=self.seed)
        if self.counterpart_of is not None:
            goal.task_skill = self.counterpart_of.skill
            goal.task_seed = self.counterpart_of.seed
        return goal


def counterparts(trial: Trial, seeds, skill: str = EXPERT) -> list[Trial]:
    """The counterparts of `trial` with these jitter seeds (numbered 1, 2, ...): `skill` writing
    its task (operator_model.TrialTask)."""
    return [Trial(skill, k, trial.character, seed=seed, counterpart_of=trial)
            for k, seed in enumerate(seeds, 1)]


def protocol(character: str, expert_trials: int, non_expert_trials: int) -> list[Trial]:
    return ([Trial(EXPERT, k, character) for k in range(1, expert_trials + 1)]
            + [Trial(NON_EXPERT, k, character) for k in range(1, non_expert_trials + 1)])


def graph_name(namespace: str, name: str) -> str:
    """A node's service / action name in the graph's namespace: ('/pair2', 'recorder/start') ->
    '/pair2/recorder/start'."""
    return ('/' + namespace.strip('/')).rstrip('/') + '/' + name


class GraphClient(Node):
    """The operator's console: service and action calls into the graph in `namespace`."""

    def __init__(self, name: str = 'mo2mo_console', namespace: str = '/', **kwargs):
        # kwargs: Node's (a context, in a test's NodeHarness)
        super().__init__(name, **kwargs)
        self.namespace = '/' + namespace.strip('/')
        at = lambda name: graph_name(self.namespace, name)   # noqa: E731
        self.set_mode = self.create_client(SetMode, at('bilateral_controller/set_mode'))
        self.estop = self.create_client(Trigger, at('bilateral_controller/estop'))
        self.start_recording = self.create_client(StartRecording, at('recorder/start'))
        self.stop_recording = self.create_client(StopRecording, at('recorder/stop'))
        self.translate_client = self.create_client(Translate, at('translator/translate'))
        self.pause_clients = [self.create_client(SetBool, at(f'{role}/sim_robot/pause'))
                              for role in ('leader', 'follower')]
        self.write = ActionClient(self, WriteCharacter, at('operator/write'))
        self.replay = ActionClient(self, Replay, at('bilateral_controller/replay'))
        self.watch = GraphWatch(self, self.namespace)
        self.alive = lambda: None

    def wait_ready(self, graph=None, timeout: float = 60.0) -> None:
        """The graph-ready condition (controller ~/status), then every service and action.
        graph: a client.graph.Graph whose processes must stay alive meanwhile."""
        if graph is not None:
            self.alive = graph.check_alive
        status = self.watch.wait_ready(timeout, alive=self.alive)
        log(f'graph ready: {status.message}')
        self.wait_for(timeout, self.set_mode, self.start_recording, self.stop_recording,
                      self.translate_client, *self.pause_clients, self.write, self.replay)

    def wait_for(self, timeout: float, *clients) -> None:
        """Until every service client and action client has matched its server; TimeoutError
        naming the first that did not within timeout [s]."""
        deadline = time.monotonic() + timeout
        for client in clients:
            is_action = isinstance(client, ActionClient)
            name = client._action_name if is_action else client.srv_name
            while not (client.wait_for_server(timeout_sec=0.2) if is_action
                       else client.wait_for_service(timeout_sec=0.2)):
                self.alive()
                if time.monotonic() > deadline:
                    raise TimeoutError(f'no {"action server" if is_action else "service"} '
                                       f'{name} after {timeout:.0f} s')

    def pause_simulation(self, paused: bool) -> None:
        """Hold the lockstep loop (it would otherwise run on, taking the CPU from training)."""
        if paused:
            self.watch.set_paused(True)
        for client in self.pause_clients:
            answer = self.call(client, SetBool.Request(data=paused))
            if not answer.success:
                raise RuntimeError(f'{client.srv_name}: {answer.message}')
        if not paused:
            self.watch.set_paused(False)

    def wait(self, future, timeout: float, what: str):
        """The answer of a call; fails fast when the loop stalls or a node process dies."""
        return self.watch.wait(future, timeout, f'answer to {what}', alive=self.alive)

    def call(self, client, request, timeout: float = 60.0):
        return self.wait(client.call_async(request), timeout, client.srv_name)

    def run_action(self, client, goal, timeout: float, on_feedback=None):
        handle = self.watch.send_goal(client, goal, 30, alive=self.alive,
                                      feedback_callback=on_feedback)
        if not handle.accepted:
            raise RuntimeError(f'goal refused: {goal}')
        return self.wait(handle.get_result_async(), timeout, 'action result').result


class Progress:
    """A one-line progress bar for action feedback (tqdm when the output is a terminal)."""

    def __init__(self, label: str):
        self.bar = progress_bar(total=100, desc=label, unit='%', leave=False,
                                bar_format='{desc} {bar} {n:.0f}%')

    def __call__(self, feedback_msg) -> None:
        self.bar.n = round(100 * feedback_msg.feedback.progress)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


#: [s] the spinner's longest wait between checks that the console is closing
SPIN_POLL_S = 0.05


@contextmanager
def console(domain_id: int | None = None, name: str = 'mo2mo_console', namespace: str = '/',
            isolate: bool = True, ros_args: list[str] | None = None,
            ros_signal_handlers: bool = True, executor_class=MultiThreadedExecutor):
    """rclpy up and a spinning GraphClient on the graph's DDS domain (domain_id, else
    $ROS_DOMAIN_ID, else with isolate a random private one the node processes inherit); shut down
    on exit. ros_args: ['--ros-args', ...] for rclpy (remaps, log levels). ros_signal_handlers:
    rclpy's (Ctrl-C shuts rclpy down, then raises KeyboardInterrupt); without, Ctrl-C raises
    KeyboardInterrupt and the client still answers: it can cancel its goal. executor_class:
    rclpy's MultiThreadedExecutor.shutdown() (Jazzy) does not wait for the callbacks in its
    pool, so a busy subscription (/clock) may meet its destroyed node ("exception was never
    retrieved"); a SingleThreadedExecutor's last callback ends with its thread."""
    if domain_id is not None or ('ROS_DOMAIN_ID' not in os.environ and isolate):
        domain = isolated_ros_environment(domain_id)
        log(f'ROS_DOMAIN_ID={domain} (to watch: ROS_DOMAIN_ID={domain} mo2mo topics)')
    rclpy.init(args=['mo2mo', *(ros_args or [])], signal_handler_options=(
        SignalHandlerOptions.ALL if ros_signal_handlers else SignalHandlerOptions.NO))
    previous = {}
    if not ros_signal_handlers and threading.current_thread() is threading.main_thread():
        # Ctrl-C raises KeyboardInterrupt even where SIGINT came in ignored (a process started in
        # the background of a shell without job control inherits SIG_IGN), SIGTERM as Ctrl-C
        previous = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
                    signal.SIGTERM: signal.signal(signal.SIGTERM, _interrupt)}
    client = GraphClient(name, namespace)
    executor = executor_class()
    executor.add_node(client)
    stop = threading.Event()

    def spin() -> None:
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_POLL_S)
        except ExternalShutdownException:   # Ctrl-C under rclpy's signal handlers
            pass
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        yield client
    finally:
        # the spinner stops before the executor does: shutdown() while it waits (rclpy 7.1.6)
        # drops the guard condition under it ('NoneType' object has no attribute 'handle').
        # No thread may still be inside rclpy when the interpreter tears down: a demo once
        # ended 'terminate called without an active exception' (SIGABRT) after its report
        stop.set()
        spinner.join(timeout=10)
        executor.shutdown()
        client.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f'signal {signum}')


def set_bilateral(client: GraphClient) -> None:
    answer = client.call(client.set_mode, SetMode.Request(mode='bilateral'))
    if not answer.success:
        raise RuntimeError(f'cannot enter bilateral mode: {answer.message}')


#: [s] how long a stop waits for what was published before it to reach the recorder: a stalled
#: reader's samples come back with the writer's next heartbeat (Fast DDS: every 3 s)
STOP_TAIL_TIMEOUT = 10.0


def stop_request() -> StopRecording.Request:
    """~/stop once what was published until now has reached the recorder (its `until`): a
    recorder behind a fast loop would otherwise cut the tail of the trial that just ended."""
    request = StopRecording.Request(timeout=STOP_TAIL_TIMEOUT)
    request.until.sec, request.until.nanosec = divmod(time.time_ns(), 1_000_000_000)
    return request


def write_trial(client: GraphClient, trial: Trial, label: str, bag_name: str | None = None,
                say=log):
    """The operator writes `trial`; recorded into the recorder's bag_name when one is given.
    Returns (the action's result, the recorder's StartRecording and StopRecording answers or
    None). Raises RuntimeError with the refusal of either."""
    started = stopped = None
    if bag_name is not None:
        labels = trial.labels()
        request = StartRecording.Request(
            bag_name=bag_name, skill=labels.pop('skill'), task=trial.character,
            trial=trial.number, labels=[KeyValue(key=k, value=v) for k, v in labels.items()])
        started = client.call(client.start_recording, request)
        if not started.success:
            raise RuntimeError(f'recorder refused {bag_name}: {started.message}')
    t0 = time.monotonic()
    progress = Progress(label)
    try:
        result = client.run_action(client.write, trial.goal(), timeout=600, on_feedback=progress)
    finally:
        progress.close()
        if bag_name is not None:
            stopped = client.call(client.stop_recording, stop_request())
    if not result.success:
        raise RuntimeError(f'writing failed: {result.message}')
    if stopped is not None and not stopped.success:
        raise RuntimeError(f'recorder stop failed: {stopped.message}')
    written = (f', {stopped.messages_written} messages '
               f'({stopped.messages_received - stopped.messages_written} dropped)'
               if stopped is not None else '')
    say(f'{label}: {result.duration:.2f} s written in {time.monotonic() - t0:.1f} s wall'
        + written)
    return result, started, stopped


def trials_to_record(trials: list[Trial], bags: Path, redo: bool) -> list[Trial]:
    """The trials whose bag is missing or incomplete (all of them with redo)."""
    return [t for t in trials
            if redo or not ((bags / t.bag_name).exists() and bag_is_complete(bags / t.bag_name))]


def record_trials(client: GraphClient, trials: list[Trial], bags: Path, redo: bool) -> int:
    """Record every trial whose bag is missing or incomplete; returns how many were recorded."""
    set_bilateral(client)
    recorded = 0
    for index, trial in enumerate(trials, 1):
        path = bags / trial.bag_name
        if path.exists() and bag_is_complete(path) and not redo:
            log(f'[{index}/{len(trials)}] {trial.bag_name}: recorded already, kept')
            continue
        if path.exists():
            shutil.rmtree(path)  # incomplete (interrupted) or --redo: record it again
        write_trial(client, trial, f'[{index}/{len(trials)}] {trial.bag_name}', trial.bag_name)
        recorded += 1
    return recorded
