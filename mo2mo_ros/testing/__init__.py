"""Launch-free testing: spin real nodes in-process, over real DDS, and shut them down cleanly."""
from mo2mo_ros.testing.graph import GraphWatch, LoopStalled
from mo2mo_ros.testing.harness import NodeHarness, isolated_ros_environment, wait_until

__all__ = ['GraphWatch', 'LoopStalled', 'NodeHarness', 'isolated_ros_environment', 'wait_until']
