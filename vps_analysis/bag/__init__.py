"""rosbag2-compatible MCAP recordings without rclpy: writing, streaming, message builders.

>>> from vps_analysis.bag import BagWriter, open_bag, image_msg      # doctest: +SKIP
"""
from .messages import (
                       AVERAGED_FIELDS,
                       CENTROID_FIELDS,
                       CentroidCloud,
                       DiagnosticStatusSpec,
                       PointFieldSpec,
                       camera_info_msg,
                       diagnostic_array,
                       header,
                       image_msg,
                       pack_centroids,
                       pointcloud2,
                       pose_stamped,
                       pose_with_covariance,
                       time_msg,
                       typestore,
                       unpack_centroids,
)
from .reader import (
    BagReader,
    DamagedChunkError,
    Frame,
    IntegrityWarning,
    Record,
    TruncatedRecordingWarning,
    open_bag,
)
from .writer import DEFAULT_QOS, BagWriter, message_definition, qos_profile_yaml, type_hash_of

__all__ = [
    "BagWriter", "open_bag", "BagReader", "Record", "Frame", "TruncatedRecordingWarning", "IntegrityWarning",
    "DamagedChunkError",
    "DEFAULT_QOS", "qos_profile_yaml", "message_definition", "type_hash_of",
    "image_msg", "camera_info_msg", "header", "time_msg", "pose_stamped", "pose_with_covariance",
    "pointcloud2", "diagnostic_array", "DiagnosticStatusSpec", "PointFieldSpec", "CENTROID_FIELDS",
    "AVERAGED_FIELDS", "CentroidCloud", "pack_centroids", "unpack_centroids", "typestore",
]
