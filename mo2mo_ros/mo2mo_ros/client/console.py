"""The operator's console of the graph: the client node that calls its services and actions,
the trials it records, and a progress bar for an action's feedback.

Shared by `mo2mo` (mo2mo_ros/cli), the demo and transfer. Over ROS only: it serves any graph
that offers the same interfaces (a real robot pair's too); namespace: the graph's.

What the console starts it owns: Ctrl-C or SIGTERM (KeyboardInterrupt, under
console(ros_signal_handlers=False)) during a goal cancels it and waits, bounded and saying so,
for its end and for both robots at rest (stop_goal), then raises GoalInterrupted; a recording
whose goal did not succeed is stopped through the recorder's ~/abandon, its bag labelled cut
short (bags.cut_short_reason), so that a resumed run records that trial again.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import signal
import sys
import threading
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from action_msgs.msg import GoalStatus

from diagnostic_msgs.msg import KeyValue
from mo2mo_msgs.action import Replay, WriteCharacter
from mo2mo_msgs.msg import RobotState
from mo2mo_msgs.srv import SetMode, StartRecording, StopRecording, Translate
from std_srvs.srv import SetBool, Trigger
from mo2mo_ros.client.environment import isolated_ros_environment
from mo2mo_ros.client.graph import log
from mo2mo_ros.client.watch import GraphWatch
from mo2mo_ros.bags import bag_cut_short, bag_is_complete
from mo2mo_ros.core.names import EXPERT, NON_EXPERT, ROLES, STATE, profile_key, robot_topic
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
        if self.counterpart_of is not None:   # the expert's, or another writer's (named)
            writer = '' if self.skill == EXPERT else f'{profile_key(self.skill)}_'
            return f'{COUNTERPART}_{self.counterpart_of.bag_name}_{writer}{self.number}'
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
    its task (operator.TrialTask)."""
    return [Trial(skill, k, trial.character, seed=seed, counterpart_of=trial)
            for k, seed in enumerate(seeds, 1)]


def protocol(character: str, expert_trials: int, non_expert_trials: int) -> list[Trial]:
    return ([Trial(EXPERT, k, character) for k in range(1, expert_trials + 1)]
            + [Trial(NON_EXPERT, k, character) for k in range(1, non_expert_trials + 1)])


def graph_name(namespace: str, name: str) -> str:
    """A node's service / action name in the graph's namespace: ('/pair2', 'recorder/start') ->
    '/pair2/recorder/start'."""
    return ('/' + namespace.strip('/')).rstrip('/') + '/' + name


#: [s of loop time] after an interrupt: the longest wait for the cancel's answer and for the
#: goal's end (the operator ends a cancelled writing within 50 periods, the controller eases a
#: replay out: seconds), then for the robots at rest (REST_TIMEOUT), then for the recorder's
#: ~/abandon (ABANDON_TIMEOUT)
CANCEL_TIMEOUT = 30.0
REST_TIMEOUT = 15.0
ABANDON_TIMEOUT = 10.0
#: [m/s], [s] at rest: every axis of each robot slower than REST_SPEED for REST_HOLD_S of its
#: state stamps (encoder noise differentiated is ~0.1 mm/s; a hand still writing, 10-100 mm/s)
REST_SPEED = 0.002
REST_HOLD_S = 0.3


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
        # stops a recording whose trial did not end: its bag is labelled cut short
        self.abandon_recording = self.create_client(StopRecording, at('recorder/abandon'))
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
                      self.abandon_recording, self.translate_client, *self.pause_clients,
                      self.write, self.replay)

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

    def run_action(self, client, goal, timeout: float, on_feedback=None, *, what: str = 'goal',
                   say=None, goal_timeout: float = 30.0, refused: str | None = None):
        """The result of an action goal (within timeout [s of loop time]). Ctrl-C / SIGTERM
        while it runs (KeyboardInterrupt) cancels it and waits for its end and the robots at
        rest (stop_goal, saying so with say, default log), then raises GoalInterrupted; one
        while the goal is being sent is held until its answer (at most goal_timeout [s]), so
        that no goal runs on unowned. RuntimeError(refused, default 'goal refused: ...') if the
        server refuses it (GoalRefused)."""
        say = say or log
        try:
            with interrupts_held() as pending:
                handle = self.watch.send_goal(client, goal, goal_timeout, alive=self.alive,
                                              feedback_callback=on_feedback)
        except Exception:
            if pending:
                raise KeyboardInterrupt(pending[0]) from None
            raise
        if not handle.accepted:
            if pending:
                raise KeyboardInterrupt(pending[0])
            # a rejection carries no reason: the server's log says it (cli/reasons.py reads it)
            raise GoalRefused(refused or f'the {what} was refused by {client._action_name}')
        result = handle.get_result_async()
        try:
            if pending:
                raise KeyboardInterrupt(pending[0])
            return self.wait(result, timeout, f'the result of the {what}').result
        except KeyboardInterrupt:
            whole = stop_goal(self, handle, result, what, say)
            raise GoalInterrupted(what, whole) from None

    def wait_at_rest(self, timeout: float = REST_TIMEOUT, roles=ROLES) -> None:
        """Until every robot's state (its velocity) says it is at rest: each axis slower than
        REST_SPEED for REST_HOLD_S of the states' stamps; TimeoutError after timeout [s of loop
        time] (client.wait: a stall or a dead process fails it sooner)."""
        future, lock, runs = Future(), threading.Lock(), {}

        def on_state(role: str, msg: RobotState) -> None:
            if future.done():
                return
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            slow = all(abs(v) < REST_SPEED for v in msg.velocity)
            with lock:
                since, _ = runs.get(role, (None, None))
                runs[role] = ((stamp if since is None else since) if slow else None, stamp)
                if len(runs) == len(roles) and all(
                        since is not None and (last - since) * 1e-9 >= REST_HOLD_S
                        for since, last in runs.values()) and not future.done():
                    future.set_result(True)
        # kept until the node is destroyed, after its spinner stopped (console()): destroyed
        # under the spinning executor, rclpy raised InvalidHandle ("destruction was requested")
        # in the spinner thread; done, their callbacks return at once
        for role in roles:
            self.create_subscription(
                RobotState, graph_name(self.namespace, robot_topic(role, STATE)),
                lambda msg, role=role: on_state(role, msg), 100)
        try:
            self.wait(future, timeout, f'the robots at rest (every axis below '
                      f'{REST_SPEED * 1e3:g} mm/s for {REST_HOLD_S:g} s)')
        finally:
            if not future.done():
                future.set_result(False)     # the callbacks stop working


class GoalRefused(RuntimeError):
    """The action server rejected the goal (nothing was started; the reason is in its log)."""


class GoalInterrupted(KeyboardInterrupt):
    """Ctrl-C / SIGTERM during a goal, which was then cancelled (stop_goal); whole: the goal
    had succeeded before the cancel reached it (its result is whole all the same)."""

    def __init__(self, what: str, whole: bool):
        super().__init__(f'{what} interrupted')
        self.what, self.whole = what, whole


@contextmanager
def interrupts_held():
    """Ctrl-C / SIGTERM inside are held, not raised: the list it yields collects them (the
    caller acts on them after the block). On the main thread only (elsewhere: a no-op)."""
    pending: list[str] = []
    if threading.current_thread() is not threading.main_thread():
        yield pending
        return
    def hold(signum, frame):
        if not pending:
            print('interrupt noted: acted on once the graph has answered the request in flight',
                  file=sys.stderr, flush=True)
        pending.append(f'signal {signum}')
    previous = {signum: signal.signal(signum, hold) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield pending
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def stop_goal(client: 'GraphClient', handle, result_future, what: str = 'goal', say=log) -> bool:
    """After an interrupt: cancel the goal of handle, wait for its end (result_future: its
    get_result_async) and for the robots at rest, each within its timeout of loop time, saying
    what it waits for and what came of it. Ctrl-C again stops the waiting (said). Returns
    whether the goal had succeeded before the cancel reached it."""
    say(f'interrupted: cancelling the {what}, then waiting for the robots to come to rest (at '
        f'most {CANCEL_TIMEOUT + REST_TIMEOUT:.0f} s of loop time; Ctrl-C again: stop waiting)')
    t0 = time.monotonic()
    whole = False
    try:
        answer = client.wait(handle.cancel_goal_async(), CANCEL_TIMEOUT, f'the cancel of the {what}')
        if answer.return_code not in (answer.ERROR_NONE, answer.ERROR_GOAL_TERMINATED):
            say(f'the cancel of the {what} was refused (code {answer.return_code}); waiting for '
                'its end all the same')
        ended = client.wait(result_future, CANCEL_TIMEOUT, f'the end of the cancelled {what}')
        whole = ended.status == GoalStatus.STATUS_SUCCEEDED
        say(ended.result.message or f'{what} ended (status {ended.status})')
        client.wait_at_rest()
        say(f'the robots are at rest, {time.monotonic() - t0:.1f} s after the interrupt')
    except KeyboardInterrupt:
        say('interrupted again: stopped waiting; the robots may still move (mo2mo estop stops '
            'them)')
    except (RuntimeError, TimeoutError) as error:   # LoopStalled, a dead node process
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        say(f'could not see the {what} end and the robots at rest: {first}; check them '
            '(mo2mo status; mo2mo estop stops them)')
    return whole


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

    def clearing(self, say):
        """say, once the bar's line is cleared (a message never lands inside the bar)."""
        def said(text: str) -> None:
            self.close()
            say(text)
        return said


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


def _abandon(client: GraphClient, what: str, holds: str, say):
    """~/abandon the running recording, an interrupt meanwhile held until the recorder answers
    (at most ABANDON_TIMEOUT of loop time); its answer, or None with the failure said."""
    try:
        with interrupts_held():
            return client.call(client.abandon_recording, StopRecording.Request(),
                               timeout=ABANDON_TIMEOUT)
    except (RuntimeError, TimeoutError) as error:
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        say(f'could not stop {what} ({first}): its bag holds {holds}; delete it (or: mo2mo '
            'record stop)')
        return None


def finish_recording(client: GraphClient, whole: bool, say=log):
    """Stop the running recording; its StopRecording answer (None if none came). whole: its
    trial ended (~/stop, its tail kept: stop_request). Else it was cut short: ~/abandon, at
    once, the bag labelled so; an interrupt meanwhile is held until the recorder answers (at most
    ABANDON_TIMEOUT of loop time: a recording left running would refuse the next trial's start),
    and a failure is said, not raised (the caller is failing already)."""
    if whole:
        return client.call(client.stop_recording, stop_request())
    answer = _abandon(client, 'the recording cut short', 'no whole trial', say)
    if answer is None:
        return None
    say(f'bag {answer.bag_path}: cut short, labelled complete: false (no reader takes it for a '
        'trial)' if answer.success else f'recorder: {answer.message}')
    return answer


def discard_recording(client: GraphClient, say=log):
    """Stop the running recording of a goal that was refused or failed and remove its bag: no
    half-made bag is left (a retry under the same name would be refused: the bag exists). Its
    ~/abandon answer (None if none came). The bag is removed where this machine sees it (the
    recorder's output_dir here) and is the one this recording made (labelled cut short); where
    it is not, what to delete is said."""
    answer = _abandon(client, 'the recording', 'no trial', say)
    if answer is None:
        return None
    if not answer.success:
        say(f'recorder: {answer.message}')
        return answer
    path = Path(answer.bag_path)
    if path.is_dir() and bag_cut_short(path):
        try:
            shutil.rmtree(path)
        except OSError as error:
            say(f'could not remove the bag {path} of the refused goal ({error.strerror or error}): '
                'delete it')
    elif path.exists():
        say(f'the bag {path} of the refused goal is not labelled cut short: left as it is')
    else:
        say(f'the bag {path} of the refused goal is on the recorder\'s machine: delete it there')
    return answer


def write_trial(client: GraphClient, trial: Trial, label: str, bag_name: str | None = None,
                say=log):
    """The operator writes `trial`; recorded into the recorder's bag_name when one is given.
    Returns (the action's result, the recorder's StartRecording and StopRecording answers or
    None). Raises RuntimeError with the refusal of either. A writing that does not succeed
    (failed, timed out, interrupted: GoalInterrupted after stop_goal) leaves its bag labelled
    cut short; a goal the operator refused (GoalRefused: nothing was written) leaves none."""
    started = stopped = None
    if bag_name is not None:
        labels = trial.labels()
        request = StartRecording.Request(
            bag_name=bag_name, skill=labels.pop('skill'), task=trial.character,
            trial=trial.number, labels=[KeyValue(key=k, value=v) for k, v in labels.items()])
        with interrupts_held() as pending:   # a recording started is a recording owned
            started = client.call(client.start_recording, request)
        if not started.success:
            raise RuntimeError(f'recorder refused {bag_name}: {started.message}')
        if pending:
            finish_recording(client, False, say)
            raise KeyboardInterrupt(pending[0])
    t0 = time.monotonic()
    progress = Progress(label)
    whole = refused = False
    try:
        result = client.run_action(client.write, trial.goal(), timeout=600, on_feedback=progress,
                                   what=f'writing of {label}', say=progress.clearing(say))
        whole = result.success
    except GoalInterrupted as interrupted:
        whole = interrupted.whole      # it had ended before the cancel: the trial is whole
        raise
    except GoalRefused:
        refused = True
        raise
    finally:
        progress.close()
        if bag_name is not None:
            stopped = (discard_recording(client, say) if refused
                       else finish_recording(client, whole, say))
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
        if path.exists():  # incomplete (cut short, a recorder killed) or --redo: record it again
            why = bag_cut_short(path) or ('--redo' if redo else 'not closed by its recorder')
            log(f'[{index}/{len(trials)}] {trial.bag_name}: {why}: recording it again')
            shutil.rmtree(path)
        write_trial(client, trial, f'[{index}/{len(trials)}] {trial.bag_name}', trial.bag_name)
        recorded += 1
    return recorded
