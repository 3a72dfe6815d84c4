"""Pure builders of ROS 2 messages (rosbags typestore objects, no rclpy) and the one
PointCloud2 layout of the package's centroid clouds.

The centroid cloud layout (DESIGN.md, Interfaces): one point per identified feature,
little-endian, every FLOAT64 aligned on 8 bytes:

=============  ========  ======  ===================================================
field          datatype  offset  meaning
=============  ========  ======  ===================================================
id             UINT32    0       feature id, row-major on the target (4 bytes padding)
x, y           FLOAT64   8, 16   raw-image pixel centroid (px)
area           FLOAT64   24      px^2
x_corrected    FLOAT64   32      ideal pinhole projection of the circle's centre (px of
y_corrected    FLOAT64   40      K, distortion and tilt bias removed), NaN when unknown
n              UINT32    48      averaged clouds only: frames averaged (4 bytes padding)
std_x, std_y   FLOAT64   56, 64  averaged clouds only: std of the block's x, y (px)
=============  ========  ======  ===================================================

point_step is 48 (per-frame) or 72 (averaged). :func:`pack_centroids` and
:func:`unpack_centroids` are the only implementation; the rclpy converters in
``vps_centroid.ros.convert`` call them too. :func:`unpack_centroids` reads any
PointCloud2 by its field list (offsets, datatypes, endianness), not by assuming this
layout, so clouds from other writers decode as long as ``id``, ``x`` and ``y`` exist.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from vps_centroid.errors import RecordingError

__all__ = [
    "typestore", "time_msg", "header", "image_msg", "camera_info_msg", "pose_stamped",
    "pose_with_covariance", "pointcloud2", "diagnostic_array", "DiagnosticStatusSpec",
    "PointFieldSpec", "CENTROID_FIELDS", "AVERAGED_FIELDS", "CentroidCloud",
    "pack_centroids", "unpack_centroids", "POINTFIELD_DTYPES",
]

#: sensor_msgs/PointField datatype constant -> numpy dtype (little-endian form).
POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4", 7: "<f4", 8: "<f8"}
_UINT32, _FLOAT64 = 6, 8


@dataclass(frozen=True)
class PointFieldSpec:
    """One sensor_msgs/PointField: name, byte offset, datatype constant, count."""

    name: str
    offset: int
    datatype: int
    count: int = 1


#: Per-frame centroid cloud fields (point_step 48).
CENTROID_FIELDS = (
    PointFieldSpec("id", 0, _UINT32),
    PointFieldSpec("x", 8, _FLOAT64),
    PointFieldSpec("y", 16, _FLOAT64),
    PointFieldSpec("area", 24, _FLOAT64),
    PointFieldSpec("x_corrected", 32, _FLOAT64),
    PointFieldSpec("y_corrected", 40, _FLOAT64),
)
CENTROID_POINT_STEP = 48
#: Averaged centroid cloud fields (point_step 72).
AVERAGED_FIELDS = CENTROID_FIELDS + (
    PointFieldSpec("n", 48, _UINT32),
    PointFieldSpec("std_x", 56, _FLOAT64),
    PointFieldSpec("std_y", 64, _FLOAT64),
)
AVERAGED_POINT_STEP = 72


def _dtype(fields, point_step: int, bigendian: bool = False) -> np.dtype:
    names, formats, offsets = [], [], []
    for f in fields:
        if f.datatype not in POINTFIELD_DTYPES:
            raise RecordingError(f"PointField {f.name!r} has unknown datatype {f.datatype!r}")
        base = np.dtype(POINTFIELD_DTYPES[f.datatype])
        base = base.newbyteorder(">") if bigendian and base.itemsize > 1 else base
        names.append(f.name)
        formats.append(base if f.count == 1 else (base, (f.count,)))
        offsets.append(f.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


@dataclass(frozen=True)
class CentroidCloud:
    """Decoded centroid cloud.

    Attributes
    ----------
    stamp_ns : int, ns (header stamp)
    frame_id : str
    ids : (N,) uint32
    xy : (N, 2) float64, (x, y) px, raw image
    area : (N,) float64, px^2 (NaN when the cloud has no ``area``)
    xy_corrected : (N, 2) float64, px of K (NaN when unknown)
    n : (N,) uint32 or None
        Frames averaged (averaged clouds only).
    std_xy : (N, 2) float64 or None, px (averaged clouds only)
    """

    stamp_ns: int
    frame_id: str
    ids: np.ndarray
    xy: np.ndarray
    area: np.ndarray
    xy_corrected: np.ndarray
    n: np.ndarray | None = None
    std_xy: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ids)


def pack_centroids(ids, xy, area=None, xy_corrected=None, *, n=None, std_xy=None):
    """Pack centroids into PointCloud2 bytes with the package's layout.

    Parameters
    ----------
    ids : (N,) int
    xy : (N, 2) float, (x, y) px
    area : (N,) float, px^2, optional (NaN when not given)
    xy_corrected : (N, 2) float, px, optional (NaN when not given)
    n, std_xy : (N,) int and (N, 2) float, optional
        Give both for an averaged cloud (point_step 72), neither for a per-frame one.

    Returns
    -------
    data : bytes
        ``N * point_step`` bytes, little-endian.
    fields : tuple of PointFieldSpec
    point_step : int
    """
    ids = np.asarray(ids).reshape(-1)
    count = len(ids)
    xy = np.asarray(xy, dtype=np.float64).reshape(count, 2)
    area = np.full(count, np.nan) if area is None else np.asarray(area, dtype=np.float64).reshape(count)
    xyc = (np.full((count, 2), np.nan) if xy_corrected is None
           else np.asarray(xy_corrected, dtype=np.float64).reshape(count, 2))
    if (n is None) != (std_xy is None):
        raise RecordingError("an averaged cloud needs both n and std_xy")
    if count and (ids.min() < 0 or ids.max() > 0xFFFFFFFF):
        raise RecordingError(f"feature ids must fit in UINT32, got range {ids.min()}..{ids.max()}")
    averaged = n is not None
    fields, step = (AVERAGED_FIELDS, AVERAGED_POINT_STEP) if averaged else (CENTROID_FIELDS, CENTROID_POINT_STEP)
    rec = np.zeros(count, dtype=_dtype(fields, step))
    rec["id"] = ids
    rec["x"], rec["y"] = xy[:, 0], xy[:, 1]
    rec["area"] = area
    rec["x_corrected"], rec["y_corrected"] = xyc[:, 0], xyc[:, 1]
    if averaged:
        std = np.asarray(std_xy, dtype=np.float64).reshape(count, 2)
        rec["n"] = np.asarray(n).reshape(count)
        rec["std_x"], rec["std_y"] = std[:, 0], std[:, 1]
    return rec.tobytes(), fields, step


def unpack_centroids(data, *, fields, point_step: int, width: int, height: int = 1,
                     is_bigendian: bool = False, stamp_ns: int = 0, frame_id: str = "") -> CentroidCloud:
    """Decode a PointCloud2 payload by its field list.

    ``fields`` are objects with ``name``, ``offset``, ``datatype``, ``count`` (PointFieldSpec,
    sensor_msgs PointField of rclpy, rosbags or mcap_ros2 alike).

    Raises
    ------
    RecordingError
        Missing ``id``/``x``/``y``, unknown datatype, or a buffer shorter than
        ``point_step * width * height``.
    """
    specs = [PointFieldSpec(str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in fields]
    names = {f.name for f in specs}
    missing = {"id", "x", "y"} - names
    if missing:
        raise RecordingError(f"PointCloud2 lacks centroid fields {sorted(missing)} (has {sorted(names)})")
    count = int(width) * int(height)
    buf = memoryview(data).cast("B") if not isinstance(data, np.ndarray) else data.reshape(-1).view(np.uint8)
    if len(buf) < count * int(point_step):
        raise RecordingError(f"PointCloud2 data of {len(buf)} bytes shorter than "
                             f"{count} points x point_step {point_step}")
    rec = np.frombuffer(buf, dtype=_dtype(specs, int(point_step), bool(is_bigendian)), count=count)

    def col(name, dtype=np.float64):
        return rec[name].astype(dtype) if name in names else np.full(count, np.nan)

    xy = np.column_stack([col("x"), col("y")])
    xyc = np.column_stack([col("x_corrected"), col("y_corrected")])
    averaged = {"n", "std_x", "std_y"} <= names
    return CentroidCloud(
        stamp_ns=int(stamp_ns), frame_id=str(frame_id), ids=rec["id"].astype(np.uint32), xy=xy,
        area=col("area"), xy_corrected=xyc,
        n=rec["n"].astype(np.uint32) if averaged else None,
        std_xy=np.column_stack([col("std_x"), col("std_y")]) if averaged else None)


# --------------------------------------------------------------------------------------
# rosbags typestore builders
# --------------------------------------------------------------------------------------
@lru_cache(maxsize=1)
def typestore():
    """The rosbags ROS 2 Jazzy typestore (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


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


@dataclass(frozen=True)
class DiagnosticStatusSpec:
    """What one diagnostic_msgs/DiagnosticStatus says.

    level : 0 OK, 1 WARN, 2 ERROR, 3 STALE (sent as a byte).
    values : mapping key -> value (values are sent as strings).
    """

    name: str
    level: int = 0
    message: str = ""
    hardware_id: str = ""
    values: tuple = ()

    def __post_init__(self):
        if int(self.level) not in (0, 1, 2, 3):
            raise RecordingError(f"diagnostic level must be 0..3, got {self.level!r}")
        vals = self.values.items() if isinstance(self.values, dict) else self.values
        object.__setattr__(self, "values", tuple((str(k), str(v)) for k, v in vals))


def diagnostic_array(statuses, stamp_ns: int, frame_id: str = ""):
    """diagnostic_msgs/msg/DiagnosticArray from DiagnosticStatusSpec items."""
    st, kv = _t("diagnostic_msgs/msg/DiagnosticStatus"), _t("diagnostic_msgs/msg/KeyValue")
    return _t("diagnostic_msgs/msg/DiagnosticArray")(
        header=header(stamp_ns, frame_id),
        status=[st(level=int(s.level), name=s.name, message=s.message, hardware_id=s.hardware_id,
                   values=[kv(key=k, value=v) for k, v in s.values]) for s in statuses])
