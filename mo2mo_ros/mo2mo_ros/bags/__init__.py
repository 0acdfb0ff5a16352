"""rosbag2-compatible MCAP bags (Jazzy, metadata version 9), ROS-free: no rclpy.

One module per concept (layout and the reasons for our own writer: docs/bags.md):
metadata (metadata.yaml and QoS profiles), definitions (message definitions and type hashes),
codec (RobotState CDR), writer (BagWriter, write_motion), recording (BagRecording: a writer on
its own thread), reader (find_bags, iter_bag_messages, read_motion), recovery (recover_bag,
mcap_is_closed) and completeness (bag_is_complete: closed and not labelled cut short,
bag_cut_short).
The public names are importable from here.
"""
from mo2mo_ros.bags.codec import (ROBOT_STATE_TYPE, decode_frame_id, decode_robot_state,
                                  encode_robot_state, robot_frame)
from mo2mo_ros.bags.completeness import bag_cut_short, bag_is_complete
from mo2mo_ros.bags.definitions import message_definition, type_description_hash
from mo2mo_ros.bags.errors import BagError
from mo2mo_ros.bags.metadata import (COMPLETE_LABEL, DURATION_INFINITE_NS, INTERRUPTED_LABEL,
                                     METADATA_FILE, METADATA_VERSION, ROS_DISTRO,
                                     build_metadata, cut_short_labels, cut_short_reason,
                                     dump_yaml, parse_metadata, qos_profile, read_labels,
                                     read_metadata, topic_names, write_metadata_file)
from mo2mo_ros.bags.reader import (MAX_RATE_HZ, READ_LABELS, find_bags, iter_bag_messages,
                                   read_motion)
from mo2mo_ros.bags.recording import BagRecording, RecordingSummary
from mo2mo_ros.bags.recovery import RecoveryReport, mcap_is_closed, recover_bag
from mo2mo_ros.bags.writer import (COMPRESSIONS, DEFAULT_CHUNK_SIZE, BagWriter, TopicInfo,
                                   write_motion)

__all__ = [
    'COMPLETE_LABEL', 'COMPRESSIONS', 'DEFAULT_CHUNK_SIZE', 'DURATION_INFINITE_NS',
    'INTERRUPTED_LABEL', 'MAX_RATE_HZ', 'METADATA_FILE', 'METADATA_VERSION',
    'READ_LABELS', 'ROBOT_STATE_TYPE', 'ROS_DISTRO',
    'BagError', 'BagRecording', 'BagWriter', 'RecordingSummary', 'RecoveryReport', 'TopicInfo',
    'bag_cut_short', 'bag_is_complete', 'build_metadata', 'cut_short_labels', 'cut_short_reason',
    'decode_frame_id', 'decode_robot_state', 'dump_yaml',
    'encode_robot_state',
    'find_bags', 'iter_bag_messages', 'mcap_is_closed', 'message_definition', 'parse_metadata',
    'qos_profile', 'read_labels', 'read_metadata', 'read_motion', 'recover_bag', 'robot_frame',
    'topic_names', 'type_description_hash', 'write_metadata_file', 'write_motion',
]
