"""Write rosbag2-compatible MCAP files without rclpy: :mod:`vps_centroid.bagio.writer`
(the recorder node shares it), re-exported here so that the old imports keep working."""
from vps_centroid.bagio.writer import (
    DEFAULT_QOS,
    BagWriter,
    message_definition,
    normalize_msgtype,
    qos_profile_yaml,
    type_hash_of,
)

__all__ = ["BagWriter", "qos_profile_yaml", "normalize_msgtype", "message_definition", "type_hash_of",
           "DEFAULT_QOS"]
