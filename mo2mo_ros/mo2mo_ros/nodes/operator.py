"""operator: a synthetic human hand that writes calligraphy with the leader robot.

Subscribes /leader/state and answers each state with /leader/hand_wrench
(geometry_msgs/WrenchStamped, same stamp, which lockstep simulation waits for); a re-announced
state gets the same answer again. The names are relative (core/names.robot_topic): in namespace
/pair2 they are /pair2/leader/state and /pair2/leader/hand_wrench. The hand is an
impedance to a planned path (mo2mo_ros.operator); the plan comes from a character's
strokes (config/characters.yaml) and a skill profile (config/operator_profiles.yaml).

Action ~/write (mo2mo_msgs/WriteCharacter): write one character with a skill and a trial seed,
from the first period after the goal; a goal sent before any leader state waits for one up to
peer_timeout. With task_skill set, the goal is a counterpart: the skill writing the task
(placement, size: operator.plan.TrialTask) of the trial (character, task_skill, task_seed) as
this node would plan it (same origin and size), with `seed` as its jitter seed.
Between writings the hand holds the leader where the last writing left it (hold_between_trials)
or lets go (zero force). While the controller's e-stop is latched (its ~/status, in this node's
namespace, says 'e-stop latched ...') every write goal is aborted at once with that reason, and
a writing under way when it latches is aborted too (the hand holds where it was).

Parameters are described and range-checked (parameters() below): a size <= 0 or an origin outside
the joint ranges stops the node with a message naming it. origin, size, hold_between_trials and
peer_timeout may be set while running (from the next writing); the files are read-only.
"""
from __future__ import annotations

import threading

from geometry_msgs.msg import WrenchStamped
import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node

from mo2mo_msgs.action import WriteCharacter
from mo2mo_msgs.msg import LoopStatus, RobotState
from mo2mo_ros.control.loop import ESTOP_LATCHED
from mo2mo_ros.core.names import HAND_WRENCH, LEADER, POSITION_AXES, STATE, profile_key, robot_topic
from mo2mo_ros.operator.hand import HandImpedance
from mo2mo_ros.operator.planner import plan_writing, trial_task
from mo2mo_ros.characters import find_character, load_characters
from mo2mo_ros.operator.profiles import load_profiles
from mo2mo_ros.robots.robot_model import HOME, joint_ranges
from mo2mo_ros.nodes.common import (CONTROL_QOS, LATCHED_QOS, SAMPLE_QOS, GoalAnswers, ns_to_time,
                                    run_node, time_to_ns, when)
from mo2mo_ros.nodes.params import Param, declare_parameters


def parameters() -> list[Param]:
    (x_low, x_high), (y_low, y_high), (z_low, z_high) = joint_ranges()
    return [
        Param('characters_file', '', "stroke descriptions; '' = the package's "
              'config/characters.yaml'),
        Param('profiles_file', '', "skill profiles; '' = the package's config/operator_profiles.yaml"),
        Param('origin', [0.10, 0.10], 'centre x, y of the character on the paper (applies from the '
              'next ~/write)', 'm', length=2, low=(x_low, y_low), high=(x_high, y_high),
              elements=POSITION_AXES[:2], allowed_note='the joint ranges of brush_robot.xml', live=True),
        Param('size', 0.08, 'side of the character box (applies from the next ~/write)', 'm',
              low=0.0, low_open=True, high=x_high - x_low, live=True),
        Param('rest', list(HOME), 'where every trial starts and ends (the hand first '
              'brings the leader there): the same place trial after trial', 'm', length=3,
              low=(x_low, y_low, z_low), high=(x_high, y_high, z_high), elements=POSITION_AXES,
              allowed_note='the joint ranges of brush_robot.xml', live=True),
        Param('hold_between_trials', True, 'hold the leader still between writings (false: let go)',
              live=True),
        Param('peer_timeout', 30.0, 'a write goal waits this long for a leader state', 's',
              low=0.0, low_open=True, live=True),
    ]


class OperatorNode(Node):

    def __init__(self, driven: bool = False, **kwargs):
        """driven: the composed loop (nodes/robot_loop.py) calls hand_force() directly: no
        state subscription."""
        super().__init__('operator', **kwargs)
        self.lock = threading.Lock()  # for multithreaded hosts; callbacks never block
        values = declare_parameters(self, parameters(), apply={
            'origin': 'origin', 'size': 'size', 'rest': 'rest',
            'hold_between_trials': 'hold_between_trials',
            'peer_timeout': 'peer_timeout'}, lock=self.lock)
        characters_file, profiles_file = values['characters_file'], values['profiles_file']
        self.origin = values['origin']
        self.size = values['size']
        self.rest = values['rest']
        self.hold_between_trials = values['hold_between_trials']
        self.peer_timeout = values['peer_timeout']
        self.characters = load_characters(characters_file or None)
        self.profiles = load_profiles(profiles_file or None)

        self.feedback_periods = 50
        # how the end of a writing reaches the executor's thread: called at once here (the state
        # callback is on it); a composed loop thread defers it instead (nodes/robot_loop.py)
        self.resolve = lambda end, *args: end(*args)
        self.writing = None   # the write goal's handle, from its acceptance to its end
        self.periods = 0
        self.plan = None
        self.hand = None
        self.plan_start_ns = None
        self.plan_time = 0.0
        self.hold = None   # (position, HandImpedance) between trials
        self.leader_position = None
        self.answered_stamp = -1  # the last state answered; self.wrench holds its answer
        self.wrench = WrenchStamped()
        self.wrench.header.frame_id = LEADER

        self.wrench_pub = self.create_publisher(WrenchStamped, robot_topic(LEADER, HAND_WRENCH),
                                                SAMPLE_QOS)
        self.state_sub = None if driven else self.create_subscription(
            RobotState, robot_topic(LEADER, STATE), self.on_leader_state, CONTROL_QOS)
        self.state_topic = self.resolve_topic_name(robot_topic(LEADER, STATE))
        # the controller's e-stop latch ('' when none): its ~/status says it
        self.estop_latched = ''
        self.status_sub = self.create_subscription(
            LoopStatus, 'bilateral_controller/status', self.on_controller_status, LATCHED_QOS)
        self.answers = GoalAnswers()
        self.write_server = ActionServer(
            self, WriteCharacter, '~/write', execute_callback=self.answers.execute,
            goal_callback=self.on_write_goal, handle_accepted_callback=self.on_write_accepted,
            cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.get_logger().info(
            f'operator ready: characters {sorted(self.characters)}, skills {sorted(self.profiles)}')

    def on_leader_state(self, msg: RobotState) -> None:
        stamp_ns = time_to_ns(msg.header.stamp)
        with self.lock:
            force = self.hand_force(stamp_ns, np.asarray(msg.position), np.asarray(msg.velocity))
            if force is None:
                if stamp_ns == self.answered_stamp:  # re-announced: the same answer
                    self.wrench_pub.publish(self.wrench)
                return
            wrench = self.wrench
            wrench.header.stamp = ns_to_time(stamp_ns)
            wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = (
                float(f) for f in force)
            self.wrench_pub.publish(wrench)

    def on_controller_status(self, msg: LoopStatus) -> None:
        self.set_estop_latched(msg.message if msg.message.startswith(ESTOP_LATCHED) else '')

    def set_estop_latched(self, latched: str) -> None:
        """The controller's e-stop latch (its reason, '' when none): a writing under way ends,
        new goals are refused. A composed loop calls it in the e-stop's period."""
        with self.lock:
            self.estop_latched = latched
            if not latched or self.plan is None:
                return
            goal_handle, elapsed = self.writing, self.plan_time
            self.plan = None
            self.writing = None
            self.hold = ((self.leader_position.copy(), self.hand)
                         if self.hold_between_trials and self.leader_position is not None else None)
        self.get_logger().error(f'writing stopped: {latched}')
        self.resolve(self.end_writing, goal_handle, 'estop', elapsed)

    def hand_force(self, stamp_ns: int, x: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """The hand's force [N] on the leader for its state at stamp_ns (position x [m],
        velocity v [m/s]); None for a stamp answered already (its answer is self.wrench).
        Under self.lock; the composed loop (nodes/robot_loop.py) calls it directly."""
        if stamp_ns <= self.answered_stamp:
            return None
        self.answered_stamp = stamp_ns
        self.leader_position = x
        force = np.zeros(3)
        if self.plan is not None:
            if self.plan_start_ns is None:
                self.plan_start_ns = stamp_ns
            self.plan_time = (stamp_ns - self.plan_start_ns) * 1e-9
            p, pv, press = self.plan.sample(self.plan_time)
            force = self.hand.force(p, pv, press, x, v)
            self.periods += 1
            self.track_writing()
        elif self.hold is not None:
            position, impedance = self.hold
            force = impedance.force(position, np.zeros(3), 0.0, x, v)
        return force

    def on_write_goal(self, goal) -> GoalResponse:
        problem = None
        if profile_key(goal.skill) not in self.profiles:
            problem = f'unknown skill {goal.skill!r} (have {sorted(self.profiles)})'
        elif goal.task_skill and profile_key(goal.task_skill) not in self.profiles:
            problem = (f'unknown task_skill {goal.task_skill!r} of a counterpart '
                       f'(have {sorted(self.profiles)})')
        elif self.plan is not None or self.writing is not None:
            problem = 'already writing'
        else:
            try:
                find_character(goal.character, self.characters)
            except (KeyError, ValueError) as error:  # ValueError: a KanjiVG entry it cannot plan
                problem = str(error.args[0] if error.args else error)
        if problem:
            self.get_logger().error(f'write refused: {problem}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def on_write_accepted(self, goal_handle) -> None:
        """A write goal: planned once a leader state is known (within peer_timeout), written by
        the loop's periods (hand_force), answered when its plan ends (track_writing)."""
        with self.lock:
            latched = self.estop_latched
            if not latched:
                self.writing = goal_handle   # from now on any other goal is 'already writing'
        if latched:   # accepted to be refused with the reason (a rejection carries none)
            message = f'write refused: {latched}'
            self.get_logger().error(message)
            self.answers.answer(goal_handle, 'abort',
                                WriteCharacter.Result(success=False, message=message))
            return
        when(self, lambda: self.leader_position is not None, self.peer_timeout,
             lambda known: self.start_writing(goal_handle, known))

    def start_writing(self, goal_handle, leader_known: bool) -> None:
        goal = goal_handle.request
        try:
            if not leader_known:
                raise ValueError(f'no leader state on {self.state_topic} within '
                                 f'{self.peer_timeout:g} s: is the leader sim_robot running?')
            with self.lock:
                if self.estop_latched:   # latched while the goal waited for a leader state
                    raise ValueError(f'write refused: {self.estop_latched}')
                start = self.leader_position.copy()
            profile = self.profiles[profile_key(goal.skill)]
            character = find_character(goal.character, self.characters)
            task = (trial_task(character, self.profiles[profile_key(goal.task_skill)],
                               goal.task_seed, self.size) if goal.task_skill else None)
            plan = plan_writing(character, profile, seed=goal.seed, origin=self.origin,
                                size=self.size, rest=self.rest, start=start, task=task)
        except Exception as error:  # noqa: BLE001 - the goal is answered, the node serves on
            message = str(error) if isinstance(error, (ValueError, KeyError)) else (
                f'unexpected {type(error).__name__}: {error}')
            self.get_logger().error(f'write failed: {message}')
            with self.lock:
                self.writing = None
            self.answers.answer(goal_handle, 'abort',
                                WriteCharacter.Result(success=False, message=message))
            return
        with self.lock:
            self.plan, self.hand, self.plan_start_ns, self.plan_time = (
                plan, HandImpedance.from_profile(profile), None, 0.0)
            self.periods = 0
        what = (f', the counterpart of {goal.task_skill} trial {goal.task_seed}'
                if goal.task_skill else '')
        self.get_logger().info(f'writing {goal.character!r} as {goal.skill}, seed {goal.seed}'
                               f'{what}: {plan.duration:.2f} s planned')

    def end_writing(self, goal_handle, outcome: str, elapsed: float) -> None:
        """On the executor's thread: answer the write goal ('done' or 'cancelled')."""
        result = WriteCharacter.Result()
        result.duration = float(elapsed)
        if outcome == 'cancelled':
            state, result.message = 'canceled', 'writing cancelled'
        elif outcome == 'estop':
            state, result.message = 'abort', (f'writing stopped after {elapsed:.2f} s: '
                                              f'{self.estop_latched or ESTOP_LATCHED}')
        else:
            state, result.success = 'succeed', True
            result.message = f'wrote {goal_handle.request.character!r} as ' \
                             f'{goal_handle.request.skill} in {elapsed:.2f} s'
        self.get_logger().info(result.message)
        self.answers.answer(goal_handle, state, result)

    def track_writing(self) -> None:
        """Per period while writing: feedback, cancel, and the end of the plan."""
        goal_handle = self.writing
        plan = self.plan
        outcome = None
        if self.plan_time >= plan.duration:
            outcome = 'done'
        elif self.periods % self.feedback_periods == 0:
            if goal_handle.is_cancel_requested:
                outcome = 'cancelled'
            else:
                feedback = WriteCharacter.Feedback()
                feedback.progress = float(self.plan_time / plan.duration)
                index = int(np.searchsorted(plan.t, self.plan_time))
                feedback.stroke = next((s.name for s in plan.strokes
                                        if s.start_index <= index < s.end_index), '')
                goal_handle.publish_feedback(feedback)
        if outcome:
            elapsed = plan.duration if outcome == 'done' else self.plan_time
            self.plan = None
            self.writing = None
            self.hold = (self.leader_position.copy(), self.hand) if self.hold_between_trials else None
            self.resolve(self.end_writing, goal_handle, outcome, elapsed)


def main(args=None):
    run_node(OperatorNode, args)


if __name__ == '__main__':
    main()
