"""Why the graph refused: an action goal's rejection carries no reason (action_msgs has no field
for one), but the server logs it, and every rclpy node publishes its log on /rosout. The CLI
listens there while it sends a goal and says the server's reason instead of the goal's repr.

The matching is ROS-free (reason_in); Reasons wires it to a client node."""
from __future__ import annotations

import threading
import time

#: [s] how long a refusal waits for its reason to arrive on /rosout after the rejection did
#: (the node logs it before it answers; the log travels beside the answer)
REASON_WAIT_S = 2.0


def logger_name(namespace: str, node: str) -> str:
    """The logger name an rclpy node logs under: ('/pair2', 'operator') -> 'pair2.operator'."""
    return '.'.join(part for part in (namespace.strip('/').replace('/', '.'), node) if part)


def reason_in(logs, logger: str, prefixes) -> str | None:
    """The newest of logs [(logger name, text)] from `logger` whose text starts with one of
    prefixes, with that prefix cut off; None if there is none."""
    for name, text in reversed(list(logs)):
        if name != logger:
            continue
        for prefix in prefixes:
            if text.startswith(prefix):
                return text[len(prefix):].strip()
    return None


class Reasons:
    """/rosout heard from now on by client (a rclpy Node that spins): reason(...) waits for a
    server's logged reason."""

    def __init__(self, client, namespace: str = '/'):
        from rcl_interfaces.msg import Log
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.namespace = namespace
        self.logs: list[tuple[str, str]] = []
        self.lock = threading.Lock()
        # reliable and volatile: what is logged from now on (rosout offers transient local:
        # compatible), not the last minutes of the graph's log
        self.subscription = client.create_subscription(
            Log, '/rosout', self.on_log,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def on_log(self, msg) -> None:
        with self.lock:
            self.logs.append((msg.name, msg.msg))
            del self.logs[:-100]

    def reason(self, node: str, *prefixes: str, wait: float = REASON_WAIT_S) -> str | None:
        """What `node` (in the namespace) logged last starting with one of prefixes (cut off),
        within wait [s]; None if nothing came."""
        logger = logger_name(self.namespace, node)
        deadline = time.monotonic() + wait
        while True:
            with self.lock:
                found = reason_in(self.logs, logger, prefixes)
            if found is not None or time.monotonic() > deadline:
                return found
            time.sleep(0.05)
