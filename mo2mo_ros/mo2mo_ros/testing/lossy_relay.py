"""A test-only lossy link: republishes topics with seeded loss, duplication and delay.

    relay = ros.add(LossyRelay, routes={'/leader/state': (RobotState, '/lossy/leader/state')},
                    fraction=0.05, seed=1)

The consumer is remapped onto the relay's output (`-r /leader/state:=/lossy/leader/state`), so
only that consumer sees the faults; observers of the original topic see every message. A delayed
message is held back and sent after the next message of its route (arrives late and out of order).
"""
from __future__ import annotations

from collections import Counter
import random

from rclpy.node import Node

from mo2mo_ros.nodes.common import CONTROL_QOS

FAULTS = ('dropped', 'duplicated', 'delayed')


class LossyRelay(Node):

    def __init__(self, routes: dict, fraction: float = 0.05, seed: int = 0,
                 node_name: str = 'lossy_relay', **kwargs):
        """routes: {source topic: (message type, destination topic)}; each fault in FAULTS
        happens to `fraction` of the messages of every route."""
        super().__init__(node_name, **kwargs)
        if not 0.0 <= fraction <= 1.0 / len(FAULTS):
            raise ValueError(f'fraction must be in [0, {1 / len(FAULTS):.3f}], not {fraction}')
        self.fraction = fraction
        self.random = random.Random(seed)
        self.counts = {source: Counter() for source in routes}
        self._held = {source: [] for source in routes}
        self._pubs = {}
        for source, (msg_type, destination) in routes.items():
            self._pubs[source] = self.create_publisher(msg_type, destination, CONTROL_QOS)
            self.create_subscription(msg_type, source,
                                     lambda data, source=source: self.on_message(source, data),
                                     CONTROL_QOS, raw=True)

    def on_message(self, source: str, data: bytes) -> None:
        pub, counts = self._pubs[source], self.counts[source]
        held, self._held[source] = self._held[source], []
        counts['received'] += 1
        draw = self.random.random()
        if draw < self.fraction:
            counts['dropped'] += 1
        elif draw < 2 * self.fraction:
            counts['delayed'] += 1
            self._held[source].append(data)
        else:
            pub.publish(data)
            if draw < 3 * self.fraction:
                counts['duplicated'] += 1
                pub.publish(data)
        for late in held:
            pub.publish(late)

    def total(self) -> Counter:
        return sum(self.counts.values(), Counter())
