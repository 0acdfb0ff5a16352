"""The DDS domain a process (and the node processes it starts) talks on."""
from __future__ import annotations

import os
import random
import time


def isolated_ros_environment(domain_id: int | None = None) -> int:
    """Put this process (and the subprocesses it starts) on a private, localhost-only DDS domain.

    Must run before the first rclpy.init() of the process. Returns the domain id.
    """
    if domain_id is None:
        # 1..101 stays clear of the default domain 0 and inside Fast DDS's safe port range.
        domain_id = random.Random(os.getpid() ^ time.time_ns()).randint(1, 101)
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; conflicts with the above
    return domain_id
