"""rosbag2-compatible MCAP files at the byte level, shared by the nodes and the offline tool
(no rclpy): :mod:`.writer` (what the recorder and ``vps_analysis simulate`` write) and the
rosbags typestore (:func:`typestore`). Decoding recordings into arrays is the offline
tool's (:mod:`vps_analysis.bag`).
"""
from .types import typestore
from .writer import DEFAULT_QOS, BagWriter, message_definition, normalize_msgtype, qos_profile_yaml, type_hash_of

__all__ = ["typestore", "BagWriter", "DEFAULT_QOS", "message_definition", "normalize_msgtype", "qos_profile_yaml",
           "type_hash_of"]
