"""In-process node harness for launch-free tests and scripts.

    with NodeHarness() as ros:
        robot = ros.add(SimRobotNode, parameter_overrides=[Parameter('role', value='follower')])
        probe = ros.node('probe')
        ros.wait_for_publishers(probe, '/follower/state')
        ...

Each harness owns its own rclpy Context and executor thread, so tests never share global rclpy
state; isolated_ros_environment() gives the process a private DDS domain on localhost so tests
never hear other ROS traffic on the machine.
"""
from __future__ import annotations

import threading
import time
from typing import Callable, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node

from mo2mo_ros.client.environment import isolated_ros_environment  # noqa: F401 (re-exported)

NodeT = TypeVar('NodeT', bound=Node)


def wait_until(predicate: Callable[[], bool], timeout: float = 10.0, period: float = 0.01,
               what: str = 'condition') -> None:
    """Poll predicate until it is true; raise TimeoutError naming `what` otherwise."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(period)


def destroy_node(node: Node) -> None:
    """Destroy node with its action servers and clients, which rclpy's destroy_node leaves alive:
    each holds the node's handle, so the node (its services and topics too) stayed in the graph
    until the garbage collector broke its reference cycles; a later test on the same domain then
    sent its goal to a dead /operator/write and never got an answer."""
    for waitable in list(node.waitables):
        destroy = getattr(waitable, 'destroy', None)
        if destroy is not None:
            destroy()
    node.destroy_node()


#: [s] the longest the harness's spin thread takes to see close()
SPIN_POLL_S = 0.05


class NodeHarness:
    """Nodes on one executor spinning in a background thread, with its own rclpy context."""

    def __init__(self, executor: Executor | None = None, args: list[str] | None = None):
        self.context = Context()
        rclpy.init(args=args, context=self.context)
        # one thread, as the nodes run in their own processes (see nodes/common.run_node)
        self.executor = executor or SingleThreadedExecutor(context=self.context)
        self._nodes: list[Node] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='node-harness', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # spin_once until close() says stop, so that the executor is shut down only once it no
        # longer spins: shut down under a spinning thread, rclpy's SingleThreadedExecutor may
        # still run a handler it made before, which then triggers its destroyed guard condition
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=SPIN_POLL_S)
        except rclpy.executors.ExternalShutdownException:
            pass

    def add(self, node_class: type[NodeT], **kwargs) -> NodeT:
        """Construct node_class(context=..., **kwargs) and spin it."""
        node = node_class(context=self.context, **kwargs)
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str, **kwargs) -> Node:
        """A plain node for probes: publishers, subscriptions and clients of the test itself."""
        return self.add(Node, node_name=name, **kwargs)

    def wait_for_publishers(self, node: Node, topic: str, count: int = 1, timeout: float = 10.0):
        wait_until(lambda: node.count_publishers(topic) >= count, timeout,
                   what=f'{count} publisher(s) on {topic}')

    def wait_for_subscribers(self, node: Node, topic: str, count: int = 1, timeout: float = 10.0):
        wait_until(lambda: node.count_subscribers(topic) >= count, timeout,
                   what=f'{count} subscriber(s) on {topic}')

    def publisher(self, node: Node, msg_type, topic: str, depth: int = 100,
                  timeout: float = 10.0):
        """A publisher of `node` on topic, returned once the topic has a subscriber."""
        publisher = node.create_publisher(msg_type, topic, depth)
        self.wait_for_subscribers(node, topic, timeout=timeout)
        return publisher

    def call(self, client, request, timeout: float = 30.0):
        """Call a service from the test thread and return the response."""
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {client.srv_name} not available after {timeout} s')
        future = client.call_async(request)
        wait_until(future.done, timeout, what=f'response of {client.srv_name}')
        return future.result()

    def add_nodes(self, nodes: list[Node]) -> list[Node]:
        """Spin nodes constructed elsewhere (on this harness's context), e.g. a composed graph."""
        for node in nodes:
            self._nodes.append(node)
            self.executor.add_node(node)
        return nodes

    def close(self) -> None:
        # stop spinning first: a callback running on the executor thread must not meet a
        # publisher destroyed under it
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=5.0)
        for node in reversed(self._nodes):
            destroy_node(node)
        self._nodes.clear()
        if self.context.ok():
            self.context.try_shutdown()

    def __enter__(self) -> 'NodeHarness':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
