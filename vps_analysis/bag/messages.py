"""Pure builders of ROS 2 messages (rosbags typestore objects, no rclpy).

The message layouts (the centroid cloud's PointCloud2 fields, :class:`DiagnosticStatusSpec`)
are the core's, :mod:`vps_centroid.interfaces`, re-exported here so that the old imports
keep working; the rosbags typestore is :func:`vps_centroid.bagio.typestore`.
"""
from __future__ import annotations

import numpy as np

from vps_centroid.bagio.types import typestore
from vps_centroid.errors import RecordingError
from vps_centroid.interfaces import (
    AVERAGED_FIELDS,
    AVERAGED_POINT_STEP,
    CENTROID_FIELDS,
    CENTROID_POINT_STEP,
    POINTFIELD_DTYPES,
    CentroidCloud,
    DiagnosticStatusSpec,
    PointFieldSpec,
    pack_centroids,
    unpack_centroids,
)

__all__ = [
    "typestore", "time_msg", "header", "image_msg", "camera_info_msg", "pose_stamped",
    "pose_with_covariance", "pointcloud2", "diagnostic_array", "DiagnosticStatusSpec",
    "PointFieldSpec", "CENTROID_FIELDS", "AVERAGED_FIELDS", "CENTROID_POINT_STEP", "AVERAGED_POINT_STEP",
    "CentroidCloud", "pack_centroids", "unpack_centroids", "POINTFIELD_DTYPES",
]


# --------------------------------------------------------------------------------------
# rosbags typestore builders
# --------------------------------------------------------------------------------------
def _t(name: str):
    return typestore().types[name]


def time_msg(stamp_ns: int):
    """builtin_interfaces/msg/Time from integer nanoseconds (>= 0)."""
    stamp_ns = int(stamp_ns)
    if stamp_ns < 0:
        raise RecordingError(f"stamp_ns must be >= 0, got {stamp_ns}")
    return _t("builtin_interfaces/msg/Time")(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def header(stamp_ns: int, frame_id: str = ""):
    """std_msgs/msg/Header."""
    return _t("std_msgs/msg/Header")(stamp=time_msg(stamp_ns), frame_id=str(frame_id))


def image_msg(gray, stamp_ns: int, frame_id: str = "camera"):
    """sensor_msgs/msg/Image (mono8 for uint8, mono16 little-endian for uint16).

    Parameters
    ----------
    gray : (H, W) uint8 or uint16
    """
    arr = np.asarray(gray)
    if arr.ndim != 2 or arr.dtype not in (np.uint8, np.uint16) or arr.size == 0:
        raise RecordingError(f"image_msg needs a non-empty 2-D uint8/uint16 array, got shape "
                             f"{arr.shape} dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<") if arr.itemsize > 1 else arr.dtype)
    h, w = arr.shape
    return _t("sensor_msgs/msg/Image")(
        header=header(stamp_ns, frame_id), height=h, width=w,
        encoding="mono8" if arr.dtype == np.uint8 else "mono16", is_bigendian=0,
        step=w * arr.itemsize, data=arr.reshape(-1).view(np.uint8))


def camera_info_msg(camera, stamp_ns: int, frame_id: str = "camera"):
    """sensor_msgs/msg/CameraInfo (plumb_bob, K, D, R = I, P = [K | 0]) from a CameraModel."""
    k = np.asarray(camera.K, dtype=np.float64)
    p = np.zeros((3, 4))
    p[:, :3] = k
    roi = _t("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return _t("sensor_msgs/msg/CameraInfo")(
        header=header(stamp_ns, frame_id), height=int(camera.height), width=int(camera.width),
        distortion_model="plumb_bob", d=np.asarray(camera.D, dtype=np.float64).copy(),
        k=k.reshape(-1).copy(), r=np.eye(3).reshape(-1), p=p.reshape(-1), binning_x=0, binning_y=0, roi=roi)


def _pose_msg(pose):
    q = np.asarray(pose.quaternion, dtype=np.float64)
    t = np.asarray(pose.translation_m, dtype=np.float64)
    return _t("geometry_msgs/msg/Pose")(
        position=_t("geometry_msgs/msg/Point")(x=float(t[0]), y=float(t[1]), z=float(t[2])),
        orientation=_t("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def pose_stamped(pose, stamp_ns: int, frame_id: str = "camera"):
    """geometry_msgs/msg/PoseStamped of a vps_centroid.geometry.Pose (target in camera frame)."""
    return _t("geometry_msgs/msg/PoseStamped")(header=header(stamp_ns, frame_id), pose=_pose_msg(pose))


def pose_with_covariance(pose, covariance, stamp_ns: int, frame_id: str = "camera"):
    """geometry_msgs/msg/PoseWithCovarianceStamped; ``covariance`` (6, 6) over
    (x, y, z [m], rotation about x, y, z [rad]) of the header frame, as ROS orders it."""
    cov = np.asarray(covariance, dtype=np.float64)
    if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
        raise RecordingError(f"pose covariance must be a finite (6, 6) array, got shape {cov.shape}")
    pwc = _t("geometry_msgs/msg/PoseWithCovariance")(pose=_pose_msg(pose), covariance=cov.reshape(-1).copy())
    return _t("geometry_msgs/msg/PoseWithCovarianceStamped")(header=header(stamp_ns, frame_id), pose=pwc)


def pointcloud2(ids, xy, area=None, xy_corrected=None, *, stamp_ns: int, frame_id: str = "camera",
                n=None, std_xy=None):
    """sensor_msgs/msg/PointCloud2 of centroids (layout in the module docstring)."""
    data, fields, step = pack_centroids(ids, xy, area, xy_corrected, n=n, std_xy=std_xy)
    pf = _t("sensor_msgs/msg/PointField")
    count = len(data) // step
    return _t("sensor_msgs/msg/PointCloud2")(
        header=header(stamp_ns, frame_id), height=1, width=count,
        fields=[pf(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in fields],
        is_bigendian=False, point_step=step, row_step=step * count,
        data=np.frombuffer(data, dtype=np.uint8).copy(), is_dense=True)


def diagnostic_array(statuses, stamp_ns: int, frame_id: str = ""):
    """diagnostic_msgs/msg/DiagnosticArray from DiagnosticStatusSpec items."""
    st, kv = _t("diagnostic_msgs/msg/DiagnosticStatus"), _t("diagnostic_msgs/msg/KeyValue")
    return _t("diagnostic_msgs/msg/DiagnosticArray")(
        header=header(stamp_ns, frame_id),
        status=[st(level=int(s.level), name=s.name, message=s.message, hardware_id=s.hardware_id,
                   values=[kv(key=k, value=v) for k, v in s.values]) for s in statuses])
