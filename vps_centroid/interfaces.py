"""The message layouts of the package's interfaces, pure numpy (no rclpy, no rosbags): the
one PointCloud2 layout of the centroid clouds, and what one DiagnosticStatus says.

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
``vps_centroid.ros.convert`` (rclpy messages) and :mod:`vps_analysis.bag.messages`
(rosbags messages) call them. :func:`unpack_centroids` reads any PointCloud2 by its field
list (offsets, datatypes, endianness), not by assuming this layout, so clouds from other
writers decode as long as ``id``, ``x`` and ``y`` exist.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vps_centroid.errors import ParameterError, RecordingError

__all__ = [
    "DiagnosticStatusSpec", "PointFieldSpec", "CENTROID_FIELDS", "AVERAGED_FIELDS", "CENTROID_POINT_STEP",
    "AVERAGED_POINT_STEP", "CentroidCloud", "pack_centroids", "centroid_dtype", "unpack_centroids", "read_centroids",
    "POINTFIELD_DTYPES",
    "OK", "WARN", "ERROR", "STALE",
]

#: sensor_msgs/PointField datatype constant -> numpy dtype (little-endian form).
POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4", 7: "<f4", 8: "<f8"}
_UINT32, _FLOAT64 = 6, 8
#: diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3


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


_CENTROID_DTYPE = _dtype(CENTROID_FIELDS, CENTROID_POINT_STEP)
_AVERAGED_DTYPE = _dtype(AVERAGED_FIELDS, AVERAGED_POINT_STEP)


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


def centroid_dtype(averaged: bool = False) -> np.dtype:
    """numpy structured dtype of one point of the package's PointCloud2 layout (per-frame or averaged)."""
    return _AVERAGED_DTYPE if averaged else _CENTROID_DTYPE


def pack_centroids(ids, xy, area=None, xy_corrected=None, *, n=None, std_xy=None, out=None):
    """Pack centroids into PointCloud2 bytes with the package's layout.

    Parameters
    ----------
    ids : (N,) int
    xy : (N, 2) float, (x, y) px
    area : (N,) float, px^2, optional (NaN when not given)
    xy_corrected : (N, 2) float, px, optional (NaN when not given)
    n, std_xy : (N,) int and (N, 2) float, optional
        Give both for an averaged cloud (point_step 72), neither for a per-frame one.
    out : structured array, optional
        A preallocated buffer of :func:`centroid_dtype` (``np.zeros``: its padding bytes stay 0),
        used when it holds ``N`` points; the bytes are the same as without it.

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
    dtype = _AVERAGED_DTYPE if averaged else _CENTROID_DTYPE
    rec = out[:count] if out is not None and out.dtype == dtype and len(out) >= count else np.zeros(count, dtype)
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


def read_centroids(cloud=None, *, data=None, fields=None, point_step=None, width=None, height=1,
                   is_bigendian=False, stamp_ns=0, frame_id="") -> CentroidCloud:
    """The centroids of one of the package's PointCloud2 clouds, for subscribers: the
    ``sensor_msgs_py.point_cloud2.read_points`` of ``centroids`` and ``centroids_averaged``.

    Pass the message itself (an rclpy ``sensor_msgs.msg.PointCloud2``, a rosbags or
    mcap_ros2 decoded one: anything with ``data``, ``fields``, ``point_step``, ``width``,
    ``height``, ``is_bigendian`` and optionally ``header``), or those fields by keyword.
    Pure numpy: no rclpy, no sensor_msgs_py.

    >>> from vps_centroid.interfaces import read_centroids           # doctest: +SKIP
    >>> def on_centroids(msg):                                        # doctest: +SKIP
    ...     c = read_centroids(msg)
    ...     for i, (x, y) in zip(c.ids, c.xy): ...

    Returns
    -------
    CentroidCloud
        ``ids`` (N,), ``xy`` (N, 2) px, ``area``, ``xy_corrected`` and, for averaged clouds,
        ``n`` and ``std_xy``; ``stamp_ns`` and ``frame_id`` from the header.

    Raises
    ------
    RecordingError
        A cloud without ``id``/``x``/``y`` fields or with a short buffer.
    ParameterError
        Neither a cloud nor its fields.
    """
    if cloud is not None:
        h = getattr(cloud, "header", None)
        if h is not None:
            t = h.stamp
            stamp_ns = int(t.sec) * 1_000_000_000 + int(getattr(t, "nanosec", getattr(t, "nsec", 0)))
            frame_id = str(h.frame_id)
        data, fields, point_step = cloud.data, cloud.fields, cloud.point_step
        width, height, is_bigendian = cloud.width, cloud.height, cloud.is_bigendian
    if data is None or fields is None or point_step is None or width is None:
        raise ParameterError("read_centroids needs a PointCloud2 or data, fields, point_step and width")
    if not isinstance(data, (bytes, bytearray, memoryview, np.ndarray)):
        data = bytes(data)             # rclpy's array.array('B') and lists
    return unpack_centroids(data, fields=fields, point_step=int(point_step), width=int(width),
                            height=int(height), is_bigendian=bool(is_bigendian), stamp_ns=stamp_ns,
                            frame_id=frame_id)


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
