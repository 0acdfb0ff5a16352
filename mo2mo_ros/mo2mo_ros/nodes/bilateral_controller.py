"""bilateral_controller: 4-channel bilateral control and motion-copy replay of the brush robots.

Subscribes /leader/state and /follower/state (mo2mo_msgs/RobotState) and answers each control
period with /leader/command and /follower/command (mo2mo_msgs/RobotCommand, stamped with the
state they answer, which is what lockstep simulation waits for). Publishes what the
motion-copying system saves, /motion/leader and /motion/follower (RobotState: position,
pseudo-derivative velocity, RFOB force estimate), and during a replay /motion/virtual_leader
(the saved trajectory sample of each period, without ease-in and ease-out). The names are
relative (core/names.robot_topic, motion_topic): in namespace /pair2 they are
/pair2/leader/state, /pair2/motion/leader, ...

Modes: idle (gravity compensation only: the robots float, zero force otherwise), bilateral
(teleoperation), motion_copy (the ~/replay action, mo2mo_msgs/Replay: a bag's leader trajectory
is the virtual leader). Services: ~/set_mode (mo2mo_msgs/SetMode), ~/estop (std_srvs/Trigger:
zero force and idle, latched: ~/set_mode, every replay goal and the operator's ~/write goals are
refused with the reason until ~/resume (std_srvs/Trigger) ends the latch; then zero force until
~/set_mode: `mo2mo mode bilateral` calls both). While latched, ~/status's message begins
'e-stop latched' (control/loop.ESTOP_LATCHED) and says since when.

Parameters (config_parameters() and parameters() below, each described with its unit and range)
are checked at start: a negative gain, a zero nominal mass, workspace_min not below
workspace_max, a period <= 0, ... stop the node with a message naming the parameter. The gains,
observers, masses, workspace and period are read-only (the law and its observers are built from
them at start); watchdog_periods, hold_timeout, stall_timeout, peer_timeout, sync_duration, the
replay's ease_in_duration, ease_out_lift, trajectory_topic and limits apply at once when set within
range.

The logic (modes, lockstep matching, hold, watchdog, e-stop, replay stepping) is ROS-free in
control/loop.py (ControlLoop); this node carries its inputs and outputs over ROS, and
robot_loop drives the same ControlLoop without topics.

Safety (docs/robot_loop.md, "Safety"), every check on the steady clock: in bilateral mode a robot
whose partner's state is older than hold_timeout (50 ms) is sent zero force until the partner is
heard again (in lockstep the sims ignore it, as they wait anyway; nothing else changes); no state
for watchdog_periods -> zero force, idle. A replay is validated before it starts (workspace, speed,
acceleration, force: replay_max_*) and held to the same envelope while it runs.
"""
from __future__ import annotations

from dataclasses import fields, replace
import threading
import time
import traceback
import weakref

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from std_srvs.srv import Trigger

from mo2mo_msgs.action import Replay
from mo2mo_msgs.msg import LoopStatus, RobotCommand, RobotState
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.bags import read_motion
from mo2mo_ros.control.law import BilateralController, ControllerConfig
from mo2mo_ros.control.loop import (  # noqa: F401 - the modes, re-exported
    BILATERAL, IDLE, MOTION_COPY, RESUME_HINT, SAFETY_TICK, ControlLoop, Outputs)
from mo2mo_ros.core.names import (COMMAND, LEADER, POSITION_AXES, ROLES, STATE, VIRTUAL_LEADER, motion_topic,
                                   robot_topic)
from mo2mo_ros.core.replay import TrajectoryLimits, build_replay_plan, prepare_trajectory
from mo2mo_ros.nodes.common import (CONTROL_QOS, LATCHED_QOS, SAMPLE_QOS, STEADY_CLOCK, ReusedRobotCommand,
                                    GoalAnswers, ReusedRobotState, in_thread, ns_to_time,
                                    robot_command, robot_state, run_node, time_to_ns, when)
from mo2mo_ros.nodes.diagnostics import watch_controller
from mo2mo_ros.nodes.params import TOPIC_NAME, Param, bag_topic, declare_parameters, ordered

#: [s] longest ease-in a goal or ease_in_duration may ask for (a plan is built per period)
MAX_EASE_IN = 60.0
#: [s] shortest: a replay never starts with a jerk (a goal asking for less is refused)
MIN_EASE_IN = 0.1
#: [s] the watchdog (watchdog_periods x period) is kept within these, whatever the period
WATCHDOG_RANGE = (0.1, 60.0)


_POSITIVE = dict(low=0.0, low_open=True)
# ControllerConfig's settings: (description, unit, allowed). Read-only: the observers and the law
# are built from them at start (their state depends on them), and the replay limits copy the
# workspace.
_CONFIG = {
    'period': ('control period: the one parameter of the loop (config/control_period.yaml), the '
               "robots read it too", 's', dict(high=1.0, **_POSITIVE)),
    'kp': ('position P gain (paper Table I)', '1/s^2', dict(low=0.0)),
    'kd': ('position D gain (paper Table I)', '1/s', dict(low=0.0)),
    'kf': ('force gain: common-mode acceleration = kf (f_l + f_f) / Mn', '1', dict(low=0.0)),
    'common_mode_damping': ('common-mode damping per axis: keeps the force loop stable on stiff '
                            'paper', '1/s', dict(low=0.0, length=3, elements=POSITION_AXES)),
    'pseudo_derivative_pole': ('g_pd: pseudo-derivative velocity for the PD law', 'rad/s', _POSITIVE),
    'force_filter_pole': ('g_f: RFOB force low-pass', 'rad/s', _POSITIVE),
    'dob_pole': ('DOB cut-off', 'rad/s', _POSITIVE),
    'observer_velocity_pole': ('velocity used inside DOB and RFOB', 'rad/s', _POSITIVE),
    'nominal_mass': ('Mn per axis: moving mass of the gantry stack', 'kg',
                     dict(length=3, elements=POSITION_AXES, **_POSITIVE)),
    'viscous_friction': ('known viscous friction per axis, removed by the RFOB', 'N s/m',
                         dict(low=0.0, length=3, elements=POSITION_AXES)),
    'gravity_axis_mass': ('mass carried against gravity on z', 'kg', dict(low=0.0)),
    'max_force': ('per-axis actuator command saturation', 'N', _POSITIVE),
    'workspace_min': ('lower corner of the workspace: no command pushes the tip further out, '
                      'and a replay must stay inside', 'm', dict(length=3, elements=POSITION_AXES)),
    'workspace_max': ('upper corner of the workspace', 'm', dict(length=3, elements=POSITION_AXES)),
}


#: ControllerConfig settings whose parameter has another name: the period is the loop's one
#: `control_period`, as the robots name it
PARAMETER_NAMES = {'period': 'control_period'}


def parameter_name(setting: str) -> str:
    return PARAMETER_NAMES.get(setting, setting)


def config_parameters(defaults: ControllerConfig) -> list[Param]:
    """A read-only parameter for every controller setting; vectors become float arrays."""
    names = [f.name for f in fields(ControllerConfig)]
    if set(names) != set(_CONFIG):
        raise TypeError(f'controller settings without a parameter description: '
                        f'{sorted(set(names) ^ set(_CONFIG))}')
    params = []
    for name in names:
        default = getattr(defaults, name)
        default = [float(v) for v in default] if isinstance(default, np.ndarray) else float(default)
        description, unit, allowed = _CONFIG[name]
        params.append(Param(parameter_name(name), default, description, unit, **allowed))
    return params


def parameters() -> list[Param]:
    """The controller's own parameters beside ControllerConfig's."""
    return [
        Param('mode', BILATERAL, 'mode at start (then ~/set_mode; motion copy is the ~/replay '
              'action)', choices=(IDLE, BILATERAL)),
        Param('sync_mode', 'lockstep', "lockstep: answer both robots' period k together; realtime: "
              'answer each state as it comes', choices=('lockstep', 'realtime')),
        Param('robots', list(ROLES), 'the robots driven; [follower] replays without a leader',
              choices=ROLES, min_length=1),
        Param('watchdog_periods', 5000, 'no state for this many control periods of wall time -> '
              f'zero force, idle; the time it makes with the period must be within '
              f'[{WATCHDOG_RANGE[0]:g}, {WATCHDOG_RANGE[1]:g}] s', 'periods', low=1, live=True),
        Param('hold_timeout', 0.05, "bilateral: a robot whose partner's state is older than this "
              '(wall time) gets zero force until the partner is heard again; keep it above the '
              "sims' republish_period", 's', low=0.0005, high=1.0, live=True),
        Param('stall_timeout', 1.0, "wall time a robot's state waits for the other's before the "
              'stall is reported', 's', low=0.1, high=60.0, live=True),
        Param('ready_periods', 10, '~/status says ready after this many periods answered', 'periods',
              low=1),
        Param('peer_timeout', 30.0, 'a replay goal waits this long for a follower state', 's',
              high=600.0, live=True, **_POSITIVE),
        Param('sync_duration', 1.0, 'robots that start bilateral apart are pulled together over '
              'this', 's', low=0.0, high=10.0, live=True),
        Param('ease_in_duration', 1.0, "replay: from the follower's pose to the trajectory start "
              '(a goal may give its own, within the same range)', 's', low=MIN_EASE_IN,
              high=MAX_EASE_IN, live=True),
        Param('ease_out_lift', 0.01, 'replay: lift at the end (and on a cancel), then rest with '
              'zero force; never above the workspace top', 'm', low=0.0, high=0.05, live=True),
        Param('replay_max_duration', 600.0, 'a replayed trajectory longer than this is refused '
              'while its bag is read (judged on the messages read, not the metadata)', 's',
              high=3600.0, live=True, **_POSITIVE),
        Param('trajectory_topic', motion_topic(LEADER), 'topic of the trajectory in a replayed '
              "bag; relative: in the controller's namespace (a goal may name its own)",
              pattern=TOPIC_NAME, live=True),
        Param('replay_max_force', 10.0, 'a trajectory force above this on any axis is refused '
              '(writing: 1-3 N)', 'N', high=20.0, live=True, **_POSITIVE),
        Param('replay_max_speed', 1.0, 'a trajectory faster than this between samples is refused',
              'm/s', high=2.0, live=True, **_POSITIVE),
        Param('replay_max_acceleration', 30.0, 'a trajectory accelerating faster than this (over '
              '10 ms windows) is refused (writing: < 5, translations: < 15)', 'm/s^2', high=60.0,
              live=True, **_POSITIVE),
    ]


def _robots_check(values) -> str | None:
    robots = list(values['robots'])
    if len(set(robots)) != len(robots):
        return f'robots = {robots} names a robot twice: allowed leader and/or follower once each'
    if 'follower' not in robots:
        return f'robots = {robots} must include the follower'
    if values['mode'] == BILATERAL and 'leader' not in robots:
        return f"robots = {robots}: mode {BILATERAL} needs the leader"
    return None


def _watchdog_check(values) -> str | None:
    watchdog = values['watchdog_periods'] * values['control_period']
    low, high = WATCHDOG_RANGE
    if not low <= watchdog <= high:
        return (f"watchdog_periods = {values['watchdog_periods']} with period "
                f"{values['control_period']:g} s is a watchdog of {watchdog:g} s: allowed "
                f'{low:g}-{high:g} s')
    return None


def _loop_attribute(name: str, writable: bool = True) -> property:
    """A node attribute that is the core loop's (BilateralControllerNode.loop)."""
    def get(node):
        return getattr(node.loop, name)

    def set_(node, value):
        setattr(node.loop, name, value)
    return property(get, set_ if writable else None, doc=f'ControlLoop.{name}')


class BilateralControllerNode(Node):

    def __init__(self, driven: bool = False, **kwargs):
        """driven: a loop owner in this process (nodes/robot_loop.py) calls self.loop directly:
        no state subscriptions and no safety timer (it ticks the loop itself)."""
        super().__init__('bilateral_controller', **kwargs)
        self.lock = threading.RLock()
        values = declare_parameters(
            self, config_parameters(ControllerConfig()) + parameters(),
            cross_checks=(ordered('workspace_min', 'workspace_max', 'm'), _robots_check,
                          _watchdog_check),
            apply={name: name for name in ('watchdog_periods', 'hold_timeout', 'stall_timeout',
                                           'peer_timeout', 'sync_duration', 'ease_in_duration',
                                           'ease_out_lift', 'trajectory_topic',
                                           'replay_max_duration')}
            | {name: lambda node, value, name=name: node.set_replay_limit(name, value)
               for name in ('replay_max_force', 'replay_max_speed', 'replay_max_acceleration')},
            lock=self.lock)
        self.config = ControllerConfig.from_dict({f.name: values[parameter_name(f.name)]
                                                  for f in fields(ControllerConfig)})
        self.law = BilateralController(self.config)
        initial_mode = values['mode']
        self.sync_mode = values['sync_mode']
        self.robots = tuple(values['robots'])
        # the mode machine, lockstep matching, hold and watchdog: control/loop.py; this node
        # carries its inputs and outputs over ROS
        self.loop = ControlLoop(
            self.law, self.robots, self.sync_mode, watchdog_periods=values['watchdog_periods'],
            hold_timeout=values['hold_timeout'], stall_timeout=values['stall_timeout'],
            ready_periods=values['ready_periods'], sync_duration=values['sync_duration'],
            ease_out_lift=values['ease_out_lift'],
            # a replayed trajectory must stay in the workspace and under these (checked before
            # it starts), and the replay is held to them while it runs
            replay_limits=TrajectoryLimits(
                workspace_min=self.config.workspace_min, workspace_max=self.config.workspace_max,
                max_force=values['replay_max_force'], max_speed=values['replay_max_speed'],
                max_acceleration=values['replay_max_acceleration']),
            outputs=_NodeOutputs(self))
        self.peer_timeout = values['peer_timeout']
        self.ease_in_duration = values['ease_in_duration']
        self.trajectory_topic = values['trajectory_topic']
        self.replay_max_duration = values['replay_max_duration']

        # Callbacks never block (a replay goal is answered when the control loop ends it), so
        # one thread serves all; the lock (above) guards the same state when hosted on a
        # multithreaded executor (in-process tests may use one).
        self.replay_goal = None           # the running replay's goal handle
        self.replay_plan = None           # ... and its plan (core/replay.py)
        self.replay_reserved = False      # a replay goal is accepted: no other until it ends
        # how the end of a replay reaches the executor's thread: called at once here (the state
        # callbacks are on it); a composed loop thread defers it instead (nodes/robot_loop.py)
        self.resolve = lambda end, *args: end(*args)
        # a loop owner in this process applies an e-stop in its own period (nodes/robot_loop.py):
        # estop_in_loop(called, wall) -> what it applied, or None (then it is applied here)
        self.estop_in_loop = None
        self.answers = GoalAnswers()

        self.command_pubs = {r: self.create_publisher(RobotCommand, robot_topic(r, COMMAND),
                                                      SAMPLE_QOS) for r in ROLES}
        self.motion_pubs = {r: self.create_publisher(RobotState, motion_topic(r), SAMPLE_QOS)
                            for r in ROLES}
        # refilled each period; each holds the answer to last_stamp, re-sent as is when asked again
        self._command_msgs = {r: ReusedRobotCommand() for r in ROLES}
        self._motion_msgs = {r: ReusedRobotState(r) for r in ROLES}
        # the saved trajectory as replayed (ease-in/out excluded): aligns a replay with its source
        self.virtual_leader_pub = self.create_publisher(RobotState, motion_topic(VIRTUAL_LEADER),
                                                        SAMPLE_QOS)
        self.status_pub = self.create_publisher(LoopStatus, '~/status', LATCHED_QOS)
        self._status = None
        self.diagnostics = watch_controller(self)   # /diagnostics, 1 Hz (nodes/diagnostics.py)
        self.state_subs = {} if driven else {
            role: self.create_subscription(RobotState, robot_topic(role, STATE),
                                           lambda msg, role=role: self.on_state(role, msg),
                                           CONTROL_QOS)
            for role in self.robots}
        self.loop.state_names.update({r: self.resolve_topic_name(robot_topic(r, STATE))
                                      for r in self.robots})
        self.create_service(SetMode, '~/set_mode', self.on_set_mode)
        # driven: the loop owner serves ~/estop on a thread of its own (robot_loop.EStopServer)
        if not driven:
            self.create_service(Trigger, '~/estop', self.on_estop)
        self.create_service(Trigger, '~/resume', self.on_resume)
        # hold, watchdog and stall checks on the wall clock: /clock stops when the loop does
        if not driven:
            self.create_timer(SAFETY_TICK, self.check_watchdog, clock=STEADY_CLOCK)
        self.replay_server = ActionServer(
            self, Replay, '~/replay', execute_callback=self.execute_replay,
            goal_callback=self.on_replay_goal, handle_accepted_callback=self.on_replay_accepted,
            cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.set_mode(initial_mode)
        self.publish_status()
        self.get_logger().info(
            f'controller up in {self.mode} mode ({self.sync_mode}, robots {", ".join(self.robots)}): '
            f'Kp {self.config.kp:g}, Kd {self.config.kd:g}, '
            f'Kf {self.config.kf:g}, g_pd {self.config.pseudo_derivative_pole:g} rad/s, '
            f'g_f {self.config.force_filter_pole:g} rad/s, period {self.config.period * 1e3:g} ms')

    # the loop's state and live settings (control/loop.py), as this node's
    mode = _loop_attribute('mode', writable=False)
    replay = _loop_attribute('replay', writable=False)
    pending = _loop_attribute('pending', writable=False)
    last_stamp = _loop_attribute('last_stamp', writable=False)
    last_state_wall = _loop_attribute('last_state_wall', writable=False)
    periods_answered = _loop_attribute('periods_answered', writable=False)
    stalled = _loop_attribute('stalled', writable=False)
    period_mismatch_logged = _loop_attribute('period_mismatch_logged', writable=False)
    limit_hits = _loop_attribute('limit_hits', writable=False)
    holding = _loop_attribute('holding', writable=False)
    hold_count = _loop_attribute('hold_count', writable=False)
    period_ns = _loop_attribute('period_ns', writable=False)
    watchdog_periods = _loop_attribute('watchdog_periods')
    hold_timeout = _loop_attribute('hold_timeout')
    stall_timeout = _loop_attribute('stall_timeout')
    ready_periods = _loop_attribute('ready_periods', writable=False)
    sync_duration = _loop_attribute('sync_duration')
    ease_out_lift = _loop_attribute('ease_out_lift')
    replay_limits = _loop_attribute('replay_limits')

    def set_replay_limit(self, name: str, value: float) -> None:
        """A live replay_max_*: goals from now on are checked against it, and a running replay
        is held to it from the next period."""
        self.replay_limits = replace(self.replay_limits, **{name.removeprefix('replay_'): value})

    @property
    def estopped(self) -> bool:
        return self.loop.estopped

    @property
    def ready(self) -> bool:
        return self.loop.ready

    def waiting_for(self) -> str:
        return self.loop.waiting_for()

    # --- modes -------------------------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        self.loop.set_mode(mode)

    def on_set_mode(self, request, response):
        with self.lock:
            response.success, response.message = self.loop.request_mode(request.mode)
            response.mode = self.mode
        return response

    def on_estop(self, request, response):
        """Zero force, idle, latched; in a composed loop applied by the loop in its next period,
        which says when (estop_in_loop)."""
        called, wall = time.monotonic(), time.time()
        applied = self.estop_in_loop(called, wall) if self.estop_in_loop is not None else None
        if applied is None:
            with self.lock:
                self.loop.estop(called, wall)
            applied = 'zero force, idle'
        self.get_logger().error(f'E-STOP: {applied}; latched: {RESUME_HINT}')
        response.success = True
        response.message = (f'e-stop engaged and latched: {applied}; {RESUME_HINT} (answered at '
                            f'steady {time.monotonic():.6f} s)')
        return response

    def on_resume(self, request, response):
        """The explicit resume: the e-stop's latch ends; zero force until ~/set_mode."""
        with self.lock:
            response.success, response.message = self.loop.resume()
        self.get_logger().info(f'resume: {response.message}')
        return response

    # --- control loop ------------------------------------------------------------------------
    def on_state(self, role: str, msg: RobotState) -> None:
        stamp = time_to_ns(msg.header.stamp)
        with self.lock:
            # a fresh array per message; observers copy
            if self.loop.receive(role, stamp, msg.position, time.monotonic()) == 'repeat':
                # re-announced (our answer was lost or is late): the same answer, bit for bit
                self.command_pubs[role].publish(self._command_msgs[role].msg)

    # --- status, stall, watchdog -------------------------------------------------------------
    def publish_status(self) -> None:
        waiting = self.stalled or ('' if self.ready else self.waiting_for())
        latch = self.loop.latch
        status = (self.ready, self.mode, waiting, latch)
        if status == self._status:
            return
        self._status = status
        msg = LoopStatus(ready=self.ready, mode=self.mode, waiting_for=waiting)
        msg.stamp = ns_to_time(max(self.last_stamp['follower'], 0))
        if latch is not None:   # first: the operator refuses its goals on it (ESTOP_LATCHED)
            msg.message = latch.reason()
        elif self.stalled:
            msg.message = f'lockstep stalled: waiting for {waiting}'
        elif self.ready:
            msg.message = f'ready: {", ".join(self.robots)} answered every period, mode {self.mode}'
        else:
            msg.message = f'starting: waiting for {waiting or "the first periods"}'
        self.status_pub.publish(msg)

    def check_watchdog(self) -> None:
        with self.lock:
            self.loop.tick(time.monotonic())

    # --- replay action -----------------------------------------------------------------------
    def on_replay_goal(self, goal) -> GoalResponse:
        """Accepting a goal reserves the replay at once (atomically, under the lock): a second
        goal is rejected from this moment on, while the first one's bag is still being read,
        until the first has ended in any way. A goal during an e-stop is accepted and aborted at
        once with the reason (a rejection carries none: on_replay_accepted)."""
        with self.lock:
            if self.replay_reserved:
                self.get_logger().warning('replay refused: ' + (
                    'a replay is already running' if self.replay is not None
                    else 'another replay goal is being prepared'))
                return GoalResponse.REJECT
            self.replay_reserved = True
        return GoalResponse.ACCEPT

    def on_replay_accepted(self, goal_handle) -> None:
        """Read and check the bag in a worker thread (that takes time in proportion to its
        length: the hold, watchdog, e-stop and status keep their period meanwhile), wait for a
        follower state, then start the plan, which the control loop steps, with feedback, until
        it ends (replay_ended). Anything refused before the start answers the goal: nothing moved."""
        goal = goal_handle.request
        with self.lock:
            stopped = self.loop.stopped_reason()
        if stopped:
            self.refuse_replay(goal_handle, ValueError(f'{stopped}: nothing moved'))
            return
        try:
            ease = goal.ease_in_duration if goal.ease_in_duration > 0 else self.ease_in_duration
            self.check_ease_in_duration(ease)
            topic = bag_topic(self, goal.topic or self.trajectory_topic)
        except ValueError as error:
            self.refuse_replay(goal_handle, error)
            return
        limits, max_duration = self.replay_limits, self.replay_max_duration
        in_thread(self, lambda: prepare_trajectory(
            read_motion(goal.trajectory_bag, topic=topic, max_duration=max_duration),
            self.config.period, limits),
            lambda ok, prepared: self.replay_read(goal_handle, ease, limits, ok, prepared))

    def replay_read(self, goal_handle, ease, limits, ok: bool, prepared) -> None:
        if not ok:
            self.refuse_replay(goal_handle, prepared)
            return
        when(self, lambda: self.law.follower.position is not None, self.peer_timeout,
             lambda known: self.start_replay(goal_handle, ease, limits, prepared, known))

    def start_replay(self, goal_handle, ease, limits, prepared, follower_known: bool) -> None:
        try:
            if not follower_known:
                raise ValueError(f'no follower state on {self.loop.state_names["follower"]} '
                                 f'within {self.peer_timeout:g} s: is the follower sim_robot running?')
            with self.lock:
                if goal_handle.is_cancel_requested:
                    message = 'replay cancelled before it started: nothing moved'
                    self.get_logger().info(message)
                    self.answers.answer(goal_handle, 'canceled', Replay.Result(message=message))
                    return
                if self.estopped:
                    raise ValueError(f'e-stop engaged while the trajectory was read '
                                     f'({self.loop.stopped_reason()}): nothing moved')
                if limits != self.replay_limits:   # lowered (or raised) while it was read
                    prepared = prepare_trajectory(prepared, self.config.period, self.replay_limits)
                plan = self.validated_replay_plan(prepared, self.law.follower.position, ease,
                                                  prepared=True)
                self.replay_goal, self.replay_plan = goal_handle, plan
                self.loop.start_replay(plan)
        except Exception as error:  # noqa: BLE001 - answered and logged; the node serves on
            self.refuse_replay(goal_handle, error)
            return
        self.get_logger().info(f'replaying {goal_handle.request.trajectory_bag} '
                               f'({prepared.duration:.2f} s)')

    def refuse_replay(self, goal_handle, error: BaseException) -> None:
        bag = goal_handle.request.trajectory_bag
        if isinstance(error, (ValueError, OSError)):
            message = f'cannot replay {bag!r}: {error}'
            self.get_logger().error(message)
        else:   # last resort: a bug, said with its traceback
            message = f'cannot replay {bag!r}: unexpected {type(error).__name__}: {error}'
            self.get_logger().error(f'{message}\n{"".join(traceback.format_exception(error))}')
        self.answers.answer(goal_handle, 'abort', Replay.Result(success=False, message=message))

    def end_replay(self, goal_handle, plan, outcome: str) -> None:
        """On the executor's thread: answer the replay goal the loop ended."""
        result = Replay.Result()
        rms_position, rms_force = plan.rms_errors()
        result.rms_position_error = rms_position
        result.rms_force_error = rms_force
        # the saved trajectory's part that was replayed (0 when stopped during the ease-in)
        played = min(plan.index, plan.trajectory_end) - plan.trajectory_start
        result.duration = max(played, 0) * self.config.period
        if outcome == 'cancelled':
            state, result.message = 'canceled', 'replay cancelled: eased out and lifted'
        elif outcome == 'interrupted':
            state, result.message = 'abort', 'replay interrupted by e-stop or watchdog'
        else:
            state, result.success = 'succeed', True
            result.message = (f'replayed {result.duration:.2f} s: rms position error '
                              f'{np.round(rms_position * 1e3, 3).tolist()} mm, rms force error '
                              f'{np.round(rms_force, 3).tolist()} N')
            if plan.limited_periods or plan.enveloped_periods:
                result.message += (f'; held to the replay envelope: reference slowed in '
                                   f'{plan.limited_periods}, force limited in '
                                   f'{plan.enveloped_periods} periods')
        self.get_logger().info(result.message)
        self.answers.answer(goal_handle, state, result)

    def execute_replay(self, goal_handle):
        """The answer of a replay goal that has ended (self.answers): the reservation taken when
        the goal was accepted is released however it ended."""
        with self.lock:
            self.replay_reserved = False
        return self.answers.execute(goal_handle)

    @staticmethod
    def check_ease_in_duration(ease_in: float) -> None:
        if not np.isfinite(ease_in):
            raise ValueError(f'ease_in_duration {ease_in} s is not finite')
        if ease_in > MAX_EASE_IN:
            raise ValueError(f'ease_in_duration {ease_in:g} s is longer than the {MAX_EASE_IN:g} s '
                             'allowed')
        if ease_in < MIN_EASE_IN:
            raise ValueError(f'ease_in_duration {ease_in:g} s is shorter than the '
                             f'{MIN_EASE_IN:g} s allowed')

    def validated_replay_plan(self, motion, start, ease_in: float, prepared: bool = False):
        """The replay plan, once the trajectory (unless `prepared` by prepare_trajectory with
        the same limits already) and its ease-in and ease-out are inside replay_limits
        (workspace, replay_max_force, replay_max_speed, replay_max_acceleration); ValueError
        naming the first offending sample otherwise, before anything moves."""
        self.check_ease_in_duration(ease_in)
        return build_replay_plan(motion, start, self.config.period, ease_in=ease_in,
                                 lift=self.ease_out_lift, limits=self.replay_limits,
                                 prepared=prepared)

    def interrupt_replay(self) -> None:
        self.loop.interrupt_replay()

    def replay_feedback(self, replay) -> None:
        """Every feedback period of a running replay: a cancel requested, the feedback."""
        goal_handle = self.replay_goal
        if goal_handle.is_cancel_requested:
            self.loop.cancel_replay()
        feedback = Replay.Feedback()
        feedback.progress = replay.progress
        if replay.position_error:
            feedback.position_error = replay.position_error[-1]
            feedback.force_error = replay.force_error[-1]
        goal_handle.publish_feedback(feedback)

    def replay_ended(self, outcome: str) -> None:
        goal_handle, plan = self.replay_goal, self.replay_plan
        self.replay_goal = self.replay_plan = None
        if goal_handle is not None:
            self.resolve(self.end_replay, goal_handle, plan, outcome)


class _NodeOutputs(Outputs):
    """The loop's outputs as the node's publishers and log (held weakly: no node cycle)."""

    def __init__(self, node: BilateralControllerNode):
        self.node = weakref.ref(node)

    def command(self, role, stamp_ns, force, observer) -> None:
        node = self.node()
        node.command_pubs[role].publish(node._command_msgs[role].fill(stamp_ns, force))
        if observer is not None:
            node.motion_pubs[role].publish(node._motion_msgs[role].fill(
                stamp_ns, observer.position, observer.velocity, observer.external_force))

    def cache_command(self, role, stamp_ns, force) -> None:
        self.node()._command_msgs[role].fill(stamp_ns, force)

    def zero_force(self, role) -> None:
        self.node().command_pubs[role].publish(robot_command(0, np.zeros(3)))

    def virtual_leader(self, stamp_ns, position, velocity, force) -> None:
        self.node().virtual_leader_pub.publish(robot_state(stamp_ns, VIRTUAL_LEADER, position,
                                                           velocity, force))

    def status_changed(self) -> None:
        self.node().publish_status()

    def replay_feedback(self, replay) -> None:
        self.node().replay_feedback(replay)

    def replay_ended(self, outcome: str) -> None:
        self.node().replay_ended(outcome)

    def event(self, kind: str, message: str) -> None:
        # one call site per kind (and severity): rclpy throttles per call site
        log = self.node().get_logger()
        if kind == 'mode':
            log.info(message)
        elif kind == 'hold':
            log.info(message, throttle_duration_sec=1.0)
        elif kind == 'hold_realtime':
            log.warning(message, throttle_duration_sec=1.0)
        elif kind == 'heard_again':
            log.info(message, throttle_duration_sec=1.0)
        elif kind == 'limit':
            log.warning(message, throttle_duration_sec=1.0)
        elif kind == 'stall':
            log.warning(message)
        elif kind == 'resumed':
            log.info(message)
        else:   # watchdog, period_mismatch
            log.error(message)


def main(args=None):
    run_node(BilateralControllerNode, args)


if __name__ == '__main__':
    main()
