"""Launch-free testing: spin real nodes in-process, over real DDS, and shut them down cleanly.

GraphWatch, LoopStalled and isolated_ros_environment live in mo2mo_ros.client (the CLI and the
tools use them too); re-exported here for the tests."""
from mo2mo_ros.client.environment import isolated_ros_environment
from mo2mo_ros.client.watch import GraphWatch, LoopStalled
from mo2mo_ros.testing.harness import NodeHarness, wait_until

__all__ = ['GraphWatch', 'LoopStalled', 'NodeHarness', 'isolated_ros_environment', 'wait_until']
