"""GraphWatch and its constants live in mo2mo_ros.client.watch (the CLI and tools use them too);
re-exported here for the tests."""
from mo2mo_ros.client.watch import *  # noqa: F401,F403
from mo2mo_ros.client.watch import ROSOUT_QOS, STALL_GRACE_S, STATUS_TOPIC, status_topic  # noqa: F401
