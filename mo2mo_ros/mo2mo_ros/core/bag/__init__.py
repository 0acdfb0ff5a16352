"""rosbag2-compatible MCAP bags (Jazzy, metadata version 9), ROS-free: no rclpy.

One module per concept (layout and the reasons for our own writer: docs/bags.md):
metadata (metadata.yaml and QoS profiles), definitions (message definitions and type hashes),
codec (RobotState CDR), writer (BagWriter, write_motion), recording (BagRecording: a writer on
its own thread), reader (find_bags, iter_bag_messages, read_motion) and recovery (recover_bag,
bag_is_complete).
The public names are importable from here.
"""
from mo2mo_ros.core.bag.codec import (ROBOT_STATE_TYPE, decode_frame_id, decode_robot_state,
                                      encode_robot_state, robot_frame)
from mo2mo_ros.core.bag.definitions import message_definition, type_description_hash
from mo2mo_ros.core.bag.errors import BagError
from mo2mo_ros.core.bag.metadata import (DURATION_INFINITE_NS, METADATA_FILE, METADATA_VERSION,
                                         ROS_DISTRO, build_metadata, dump_yaml, parse_metadata,
                                         qos_profile, read_labels, read_metadata, topic_names,
                                         write_metadata_file)
from mo2mo_ros.core.bag.reader import (MAX_RATE_HZ, READ_LABELS, find_bags, iter_bag_messages,
                                       read_motion)
from mo2mo_ros.core.bag.recording import BagRecording, RecordingSummary
from mo2mo_ros.core.bag.recovery import (RecoveryReport, bag_is_complete, mcap_is_closed,
                                         recover_bag)
from mo2mo_ros.core.bag.writer import (COMPRESSIONS, DEFAULT_CHUNK_SIZE, BagWriter, TopicInfo,
                                       write_motion)

__all__ = [
    'COMPRESSIONS', 'DEFAULT_CHUNK_SIZE', 'DURATION_INFINITE_NS', 'MAX_RATE_HZ', 'METADATA_FILE',
    'METADATA_VERSION', 'READ_LABELS', 'ROBOT_STATE_TYPE', 'ROS_DISTRO',
    'BagError', 'BagRecording', 'BagWriter', 'RecordingSummary', 'RecoveryReport', 'TopicInfo',
    'bag_is_complete', 'build_metadata', 'decode_frame_id', 'decode_robot_state', 'dump_yaml',
    'encode_robot_state',
    'find_bags', 'iter_bag_messages', 'mcap_is_closed', 'message_definition', 'parse_metadata',
    'qos_profile', 'read_labels', 'read_metadata', 'read_motion', 'recover_bag', 'robot_frame',
    'topic_names', 'type_description_hash', 'write_metadata_file', 'write_motion',
]
