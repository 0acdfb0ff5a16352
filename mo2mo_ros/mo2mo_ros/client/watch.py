"""Waiting on the motion-copying graph: its "graph ready" condition and stall reports.

The condition is the latched ~/status (mo2mo_msgs/LoopStatus) of bilateral_controller: ready
once every robot it drives has advanced through its answers. Stalls are logged by the node that
waits ("lockstep stalled: ... waiting for <topic> stamped <t>") and reach /rosout.
"""
from __future__ import annotations

import time
import uuid

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Log
from rclpy.action.client import ActionClient, ClientGoalHandle
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mo2mo_msgs.msg import LoopStatus
from unique_identifier_msgs.msg import UUID
from mo2mo_ros.nodes.common import LATCHED_QOS
from mo2mo_ros.nodes.diagnostics import LOOP_TIME_KEY, TOPIC as DIAGNOSTICS_TOPIC

# what rcl's /rosout publishers offer (transient local, depth 1000): a late subscriber still
# gets what was logged before it matched
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)

STATUS_TOPIC = '/bilateral_controller/status'   # of the pair in the root namespace
STALL_MARK = 'lockstep stalled'
RESUME_MARK = 'lockstep running again'
#: A reported stall fails a wait only when the loop has not run again for this long [s]: a real
#: deadlock never resumes, while a starved machine (load 10 on 2 cores) pauses processes for
#: seconds and the loop then goes on.
STALL_GRACE_S = 15.0
#: A goal request unanswered this long is sent again, with the same goal id [s]
GOAL_RESEND_S = 3.0
#: wait()'s timeout counts the loop's own time (the controller's answered stamps, from its
#: /diagnostics) when it reports one: a loaded machine that runs the loop at a tenth of real time
#: gets ten times the wall time. It fails all the same when the loop has not advanced for
#: `timeout` of wall time, or after this many timeouts of wall time.
WALL_BACKSTOP = 30.0


class LoopStalled(RuntimeError):
    """The lockstep loop stopped advancing; the message names what it waits for."""


def status_topic(namespace: str = '/') -> str:
    """The controller's ~/status of the robot pair in namespace (/pair2/bilateral_controller/status)."""
    return ('/' + namespace.strip('/')).rstrip('/') + STATUS_TOPIC


class GraphWatch:
    """Follows the controller's status and /rosout of a graph, from one node of the caller's.

    namespace: the robot pair's (motion_copy_system --namespace); stalls are any node's."""

    def __init__(self, node: Node, namespace: str = '/'):
        self.status: LoopStatus | None = None
        self.stalls: list[str] = []          # every stall reported
        self.pending: dict[str, tuple[float, str]] = {}   # node -> (when, report), not resumed
        self.paused = False   # the caller paused the sims: a silent loop is what it asked for
        self.status_topic = status_topic(namespace)
        # the controller's diagnostics status (nodes/diagnostics.py names it by the node)
        self.loop_status = f'{self.status_topic.rsplit("/", 1)[0].lstrip("/")}: control loop'
        self.loop_time: float | None = None      # [s] of the last period answered
        self.loop_advanced = 0.0                 # wall time it last grew
        node.create_subscription(LoopStatus, self.status_topic, self._on_status, LATCHED_QOS)
        node.create_subscription(Log, '/rosout', self._on_log, ROSOUT_QOS)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, 10)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.loop_status:
                value = next((v.value for v in status.values if v.key == LOOP_TIME_KEY), None)
                if value is not None:
                    if self.loop_time is None or float(value) > self.loop_time:
                        self.loop_advanced = time.monotonic()
                    self.loop_time = float(value)

    def _on_status(self, msg: LoopStatus) -> None:
        self.status = msg

    def _on_log(self, msg: Log) -> None:
        if msg.level >= Log.WARN and STALL_MARK in msg.msg:
            self.stalls.append(f'{msg.name}: {msg.msg}')
            if not self.paused:
                self.pending[msg.name] = (time.monotonic(), f'{msg.name}: {msg.msg}')
        elif RESUME_MARK in msg.msg:
            self.pending.pop(msg.name, None)

    def set_paused(self, paused: bool) -> None:
        """The caller paused (or resumed) the simulation: stalls reported meanwhile are not stalls."""
        self.paused = paused
        self.pending.clear()

    def check(self, grace: float = STALL_GRACE_S) -> None:
        """Raise LoopStalled if a node reported a stall and has not run again within grace."""
        now = time.monotonic()
        stuck = [report for since, report in self.pending.values() if now - since >= grace]
        if stuck:
            raise LoopStalled('; '.join(stuck))

    @property
    def ready(self) -> bool:
        return self.status is not None and self.status.ready

    def wait_ready(self, timeout: float = 60.0, alive=lambda: None) -> LoopStatus:
        """Block until the graph is ready; TimeoutError naming what it waits for otherwise.
        alive: called while waiting, to raise if a process of the graph died."""
        deadline = time.monotonic() + timeout
        while not self.ready:
            self.check()
            alive()
            if time.monotonic() > deadline:
                what = (f'no {self.status_topic} (is bilateral_controller running?)'
                        if self.status is None else self.status.message)
                raise TimeoutError(f'graph not ready after {timeout:.0f} s: {what}')
            time.sleep(0.02)
        return self.status

    def wait(self, future, timeout: float, what: str, alive=lambda: None):
        """Block until an rclpy future is done; fails fast on a stall or a dead process.

        timeout [s] is of the loop's time while the controller reports it (WALL_BACKSTOP), of
        wall time otherwise or while the loop does not advance."""
        start = time.monotonic()
        loop_start = self.loop_time
        while not future.done():
            self.check()
            alive()
            now = time.monotonic()
            if loop_start is None:
                loop_start = self.loop_time
            if loop_start is None:
                if now - start > timeout:
                    raise TimeoutError(f'no {what} after {timeout:.0f} s')
            elif self.loop_time - loop_start > timeout:
                raise TimeoutError(f'no {what} after {timeout:.0f} s of loop time '
                                   f'({now - start:.0f} s of wall time)')
            elif now - start > WALL_BACKSTOP * timeout:
                raise TimeoutError(f'no {what} after {now - start:.0f} s of wall time, in which '
                                   f'the loop ran {self.loop_time - loop_start:.1f} s')
            elif now - max(self.loop_advanced, start) > timeout and not self.paused:
                raise TimeoutError(f'no {what}: the loop has not advanced for '
                                   f'{now - max(self.loop_advanced, start):.0f} s')
            time.sleep(0.01)
        return future.result()

    def send_goal(self, client: ActionClient, goal, timeout: float, alive=lambda: None,
                  feedback_callback=None) -> ClientGoalHandle:
        """Send an action goal and return its handle, resending the request with the same goal
        id every GOAL_RESEND_S until an answer comes.

        wait_for_server() says the client's side has matched, not that the server's reply writer
        has matched the client: while discovery is half done (seconds on a busy machine) the
        server executes the goal and its answer is lost. A resend of a goal the server already
        holds is answered "rejected"; a result request then tells that goal from a refused one.
        """
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        deadline = time.monotonic() + timeout
        futures, next_send = [], 0.0
        while not any(f.done() for f in futures):
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f'no goal response after {timeout:.0f} s '
                                   f'({len(futures)} requests)')
            if now >= next_send:
                futures.append(client.send_goal_async(goal, feedback_callback=feedback_callback,
                                                      goal_uuid=goal_id))
                next_send = now + GOAL_RESEND_S
            self.check()
            alive()
            time.sleep(0.01)
        answers = [f.result() for f in futures if f.done()]
        response = next((a for a in answers if a.accepted), answers[0])
        sent = len(futures)
        if response.accepted or sent == 1:
            return response
        # refused on a resend: an earlier request may have been accepted (its answer lost). The
        # server answers a result request for a goal it does not hold at once, with "unknown";
        # for one it holds, when the goal ends.
        held = ClientGoalHandle(client, goal_id,
                                client._action_type.Impl.SendGoalService.Response(accepted=True))
        probe = held.get_result_async()
        try:
            unknown = self.wait(probe, GOAL_RESEND_S, 'result probe',
                                alive=alive).status == GoalStatus.STATUS_UNKNOWN
        except TimeoutError:
            unknown = False      # still running: the server holds it
        return response if unknown else held
