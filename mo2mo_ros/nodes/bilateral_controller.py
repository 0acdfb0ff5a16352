"""bilateral_controller: 4-channel bilateral control and motion-copy replay of the brush robots.

Subscribes /leader/state and /follower/state (mo2mo_msgs/RobotState) and answers each control
period with /leader/command and /follower/command (mo2mo_msgs/RobotCommand, stamped with the
state they answer, which is what lockstep simulation waits for). Publishes what the
motion-copying system saves, /motion/leader and /motion/follower (RobotState: position,
pseudo-derivative velocity, RFOB force estimate), and during a replay /motion/virtual_leader
(the saved trajectory sample of each period, without ease-in and ease-out).

Modes: idle (gravity compensation only: the robots float, zero force otherwise), bilateral
(teleoperation), motion_copy (the ~/replay action, mo2mo_msgs/Replay: a bag's leader trajectory
is the virtual leader). Services: ~/set_mode (mo2mo_msgs/SetMode), ~/estop (std_srvs/Trigger:
zero force and idle until set_mode is called again).
"""
from __future__ import annotations

from dataclasses import fields
import threading
import time

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from std_srvs.srv import Trigger

from mo2mo_msgs.action import Replay
from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.core.bag_io import read_motion
from mo2mo_ros.core.control import GRAVITY, BilateralController, ControllerConfig
from mo2mo_ros.core.replay import build_replay_plan
from mo2mo_ros.nodes.common import (CONTROL_QOS, ReusedRobotCommand, ReusedRobotState,
                                    robot_command, robot_state, run_node, time_to_ns)

IDLE, BILATERAL, MOTION_COPY = 'idle', 'bilateral', 'motion_copy'
ROLES = ('leader', 'follower')


def declare_config(node: Node, defaults: ControllerConfig) -> ControllerConfig:
    """Declare a ROS parameter for every controller setting; vectors become float arrays."""
    values = {}
    for f in fields(ControllerConfig):
        default = getattr(defaults, f.name)
        default = [float(v) for v in default] if isinstance(default, np.ndarray) else float(default)
        values[f.name] = node.declare_parameter(f.name, default).value
    return ControllerConfig.from_dict(values)


class BilateralControllerNode(Node):

    def __init__(self, **kwargs):
        super().__init__('bilateral_controller', **kwargs)
        self.config = declare_config(self, ControllerConfig())
        self.law = BilateralController(self.config)
        initial_mode = self.declare_parameter('mode', BILATERAL).value
        self.watchdog_periods = self.declare_parameter('watchdog_periods', 200).value
        self.sync_duration = self.declare_parameter('sync_duration', 1.0).value
        self.ease_in_duration = self.declare_parameter('ease_in_duration', 1.0).value
        self.ease_out_lift = self.declare_parameter('ease_out_lift', 0.01).value
        self.trajectory_topic = self.declare_parameter('trajectory_topic', '/motion/leader').value
        if initial_mode not in (IDLE, BILATERAL):
            raise ValueError(f"mode must be '{IDLE}' or '{BILATERAL}', not {initial_mode!r}")

        # Callbacks never block (the replay action is a coroutine the control loop resolves), so
        # one thread serves all; the lock guards the same state when hosted on a multithreaded
        # executor (in-process tests may use one).
        self.lock = threading.RLock()
        self.mode = IDLE
        self.estopped = False
        self.replay = None                # the running ReplayPlan
        self.replay_goal = None           # its goal handle
        self.replay_cancelled = False
        self.replay_finished = None       # Future resolved by the control loop
        self.feedback_periods = max(1, int(round(0.05 / self.config.period)))  # 20 Hz feedback
        self.pending = {role: None for role in ROLES}       # newest unanswered state
        self.applied = {role: self._gravity() for role in ROLES}  # force applied since last state
        self.last_state_wall = {role: None for role in ROLES}
        self.last_stamp = {role: -1 for role in ROLES}  # answered already: drop re-announcements
        self.sync_offset = np.zeros(3)
        self.sync_remaining = 0
        self.limit_hits = 0

        self.command_pubs = {r: self.create_publisher(RobotCommand, f'/{r}/command', CONTROL_QOS)
                             for r in ROLES}
        self.motion_pubs = {r: self.create_publisher(RobotState, f'/motion/{r}', CONTROL_QOS)
                            for r in ROLES}
        self._command_msgs = {r: ReusedRobotCommand() for r in ROLES}  # refilled each period
        self._motion_msgs = {r: ReusedRobotState(r) for r in ROLES}
        # the saved trajectory as replayed (ease-in/out excluded): aligns a replay with its source
        self.virtual_leader_pub = self.create_publisher(RobotState, '/motion/virtual_leader',
                                                        CONTROL_QOS)
        for role in ROLES:
            self.create_subscription(RobotState, f'/{role}/state',
                                     lambda msg, role=role: self.on_state(role, msg),
                                     CONTROL_QOS)
        self.create_service(SetMode, '~/set_mode', self.on_set_mode)
        self.create_service(Trigger, '~/estop', self.on_estop)
        self.create_timer(0.05, self.check_watchdog)
        self.replay_server = ActionServer(
            self, Replay, '~/replay', execute_callback=self.execute_replay,
            goal_callback=self.on_replay_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.set_mode(initial_mode)
        self.get_logger().info(
            f'controller up in {self.mode} mode: Kp {self.config.kp:g}, Kd {self.config.kd:g}, '
            f'Kf {self.config.kf:g}, g_pd {self.config.pseudo_derivative_pole:g} rad/s, '
            f'g_f {self.config.force_filter_pole:g} rad/s, period {self.config.period * 1e3:g} ms')

    def _gravity(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.config.gravity_axis_mass * GRAVITY])

    # --- modes -------------------------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        if mode == BILATERAL and self.mode != BILATERAL:
            # Pull the robots together gradually if they start apart, never in one jump.
            l, f = self.law.leader.position, self.law.follower.position
            self.sync_offset = (l - f) if l is not None and f is not None else np.zeros(3)
            self.sync_remaining = int(round(self.sync_duration / self.config.period))
        if mode != self.mode:
            self.get_logger().info(f'mode {self.mode} -> {mode}')
        self.mode = mode

    def on_set_mode(self, request, response):
        with self.lock:
            if request.mode not in (IDLE, BILATERAL):
                response.success = False
                response.message = (f"unknown mode {request.mode!r}: use '{IDLE}' or '{BILATERAL}' "
                                    '(motion copy runs through the ~/replay action)')
            elif self.replay is not None:
                response.success = False
                response.message = 'a replay is running: cancel it first'
            else:
                self.estopped = False
                self.set_mode(request.mode)
                response.success = True
                response.message = f'mode {self.mode}'
            response.mode = self.mode
        return response

    def publish_zero_force(self) -> None:
        """Zero actuator force to both robots at once, outside the lockstep (stamp 0)."""
        for role in ROLES:
            self.command_pubs[role].publish(robot_command(0, np.zeros(3)))

    def on_estop(self, request, response):
        with self.lock:
            self.estopped = True
            self.interrupt_replay()
            self.set_mode(IDLE)
            self.publish_zero_force()
        self.get_logger().error('E-STOP: zero force, idle; call ~/set_mode to resume')
        response.success = True
        response.message = 'e-stop engaged: zero force, idle'
        return response

    # --- control loop ------------------------------------------------------------------------
    def on_state(self, role: str, msg: RobotState) -> None:
        with self.lock:
            self.last_state_wall[role] = time.monotonic()
            if time_to_ns(msg.header.stamp) <= self.last_stamp[role]:
                return
            self.pending[role] = msg
            if self.mode == BILATERAL:
                l, f = self.pending['leader'], self.pending['follower']
                if l is None or f is None or time_to_ns(l.header.stamp) != time_to_ns(f.header.stamp):
                    return
                self.step_bilateral(l, f)
            else:
                self.step_single(role, msg)

    def observe(self, role: str, msg: RobotState) -> None:
        observer = self.law.leader if role == 'leader' else self.law.follower
        observer.update(msg.position, self.applied[role])

    def send(self, role: str, stamp_ns: int, force) -> None:
        force = np.zeros(3) if self.estopped else force
        self.applied[role] = np.asarray(force, dtype=float)
        self.command_pubs[role].publish(self._command_msgs[role].fill(stamp_ns, force))
        observer = self.law.leader if role == 'leader' else self.law.follower
        self.motion_pubs[role].publish(self._motion_msgs[role].fill(
            stamp_ns, observer.position, observer.velocity, observer.external_force))
        self.pending[role] = None
        self.last_stamp[role] = stamp_ns

    def step_bilateral(self, leader_msg, follower_msg) -> None:
        stamp = time_to_ns(leader_msg.header.stamp)
        self.observe('leader', leader_msg)
        self.observe('follower', follower_msg)
        if self.sync_remaining > 0:
            self.sync_remaining -= 1
            self.sync_offset *= self.sync_remaining / (self.sync_remaining + 1)
        tau_l, tau_f = self.law.bilateral(sync_offset=self.sync_offset)
        self.log_limits()
        self.send('leader', stamp, tau_l)
        self.send('follower', stamp, tau_f)

    def step_single(self, role: str, msg: RobotState) -> None:
        stamp = time_to_ns(msg.header.stamp)
        self.observe(role, msg)
        replay = self.replay
        if role == 'follower' and self.mode == MOTION_COPY and replay is not None and not replay.done:
            p, v, f = replay.sample()
            tau = self.law.motion_copy(p, v, f)
            if replay.in_trajectory:
                self.virtual_leader_pub.publish(robot_state(stamp, 'virtual_leader', p, v, f))
            replay.record_error(self.law.follower.position, self.law.follower.external_force)
            replay.index += 1
            self.log_limits()
            self.advance_replay(replay)
        else:
            tau = self._gravity()
        self.send(role, stamp, tau)

    def log_limits(self) -> None:
        sat = self.law.last_saturation
        if sat.force or sat.workspace:
            self.limit_hits += 1
            what = ' and '.join(w for w, hit in (('force', sat.force), ('workspace', sat.workspace)) if hit)
            self.get_logger().warning(f'{what} limit hit: command saturated '
                                      f'({self.limit_hits} periods so far)',
                                      throttle_duration_sec=1.0)

    def check_watchdog(self) -> None:
        with self.lock:
            if self.mode == IDLE:
                return
            needed = ('follower',) if self.mode == MOTION_COPY else ROLES
            limit = self.watchdog_periods * self.config.period
            now = time.monotonic()
            stale = [r for r in needed
                     if self.last_state_wall[r] is not None and now - self.last_state_wall[r] > limit]
            if not stale:
                return
            gap = max(now - self.last_state_wall[r] for r in stale)
            self.get_logger().error(
                f'no state from {", ".join(stale)} for {gap * 1e3:.0f} ms '
                f'(limit {limit * 1e3:g} ms): zero force, idle')
            self.interrupt_replay()
            self.set_mode(IDLE)
            self.publish_zero_force()

    # --- replay action -----------------------------------------------------------------------
    def on_replay_goal(self, goal) -> GoalResponse:
        with self.lock:
            if self.estopped or self.replay is not None:
                self.get_logger().warning('replay refused: ' + ('e-stop engaged' if self.estopped
                                                                else 'a replay is already running'))
                return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def execute_replay(self, goal_handle):
        """Set the plan up, then wait (without blocking the executor) for the control loop,
        which steps the plan, publishes feedback and resolves replay_finished."""
        goal = goal_handle.request
        result = Replay.Result()
        try:
            motion = read_motion(goal.trajectory_bag, topic=goal.topic or self.trajectory_topic)
            with self.lock:
                start = self.law.follower.position
                if start is None:
                    raise ValueError('no follower state received yet')
                ease = goal.ease_in_duration if goal.ease_in_duration > 0 else self.ease_in_duration
                plan = build_replay_plan(motion, start, self.config.period, ease_in=ease,
                                         lift=self.ease_out_lift)
                self.replay = plan
                self.replay_goal = goal_handle
                self.replay_cancelled = False
                self.replay_finished = Future()
                self.set_mode(MOTION_COPY)
        except (ValueError, OSError) as error:
            goal_handle.abort()
            result.success = False
            result.message = f'cannot replay {goal.trajectory_bag!r}: {error}'
            self.get_logger().error(result.message)
            return result

        self.get_logger().info(f'replaying {goal.trajectory_bag} ({motion.duration:.2f} s)')
        outcome = await self.replay_finished

        rms_position, rms_force = plan.rms_errors()
        result.rms_position_error = rms_position
        result.rms_force_error = rms_force
        result.duration = (min(plan.index, plan.trajectory_end) - plan.trajectory_start) * self.config.period
        if outcome == 'cancelled':
            goal_handle.canceled()
            result.message = 'replay cancelled: eased out and lifted'
        elif outcome == 'interrupted':
            goal_handle.abort()
            result.message = 'replay interrupted by e-stop or watchdog'
        else:
            goal_handle.succeed()
            result.success = True
            result.message = (f'replayed {result.duration:.2f} s: rms position error '
                              f'{np.round(rms_position * 1e3, 3).tolist()} mm, rms force error '
                              f'{np.round(rms_force, 3).tolist()} N')
        self.get_logger().info(result.message)
        return result

    def interrupt_replay(self) -> None:
        replay = self.replay
        if replay is not None:
            replay.trajectory_end = min(replay.trajectory_end, replay.index)
            replay.index = len(replay)
            self.finish_replay('interrupted')

    def advance_replay(self, replay) -> None:
        """Per-period bookkeeping of a running replay: feedback, cancel, completion."""
        goal_handle = self.replay_goal
        if replay.index % self.feedback_periods == 0:
            if goal_handle.is_cancel_requested and not self.replay_cancelled:
                self.replay_cancelled = True
                replay.abort_from(self.law.follower.position, self.config.period,
                                  self.ease_out_lift, 0.3)
            feedback = Replay.Feedback()
            feedback.progress = replay.progress
            if replay.position_error:
                feedback.position_error = replay.position_error[-1]
                feedback.force_error = replay.force_error[-1]
            goal_handle.publish_feedback(feedback)
        if replay.done:
            self.set_mode(IDLE)
            self.finish_replay('cancelled' if self.replay_cancelled else 'done')

    def finish_replay(self, outcome: str) -> None:
        if self.replay is None:
            return
        self.replay = None
        self.replay_goal = None
        if not self.replay_finished.done():
            self.replay_finished.set_result(outcome)


def main(args=None):
    run_node(BilateralControllerNode, args)


if __name__ == '__main__':
    main()
