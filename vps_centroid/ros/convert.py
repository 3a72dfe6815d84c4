"""Pure message <-> array conversions for the nodes (rclpy message classes, no spinning).

Every function here is tested without a running graph. Image and PointCloud2 byte
layouts are the ones of :mod:`vps_centroid.image` and :mod:`vps_centroid.interfaces`
(one implementation each); this module only moves bytes in and out of rclpy messages.
Large ``uint8[]`` fields are assigned from ``bytes`` (rclpy copies those at memcpy speed;
assigning a numpy array goes element by element, about 100x slower at 1080p).
"""
from __future__ import annotations

import numpy as np

from vps_centroid.camera import CameraModel
from vps_centroid.errors import InvalidImageError, ParameterError
from vps_centroid.image import image_from_buffer
from vps_centroid.interfaces import (
    CENTROID_FIELDS,
    CENTROID_POINT_STEP,
    ERROR,
    OK,
    STALE,
    WARN,
    PointFieldSpec,
    centroid_dtype,
    pack_centroids,
    unpack_centroids,
)

__all__ = ["stamp_ns", "time_msg", "header_msg", "gray_from_image_msg", "image_msg_from_gray",
           "compressed_msg_from_gray",
           "camera_model_from_info", "camera_info_msg", "pointcloud2_msg", "centroids_from_pointcloud2",
           "pose_stamped_msg", "pose_with_covariance_msg", "diagnostic_array_msg", "TypeHashText",
           "type_hash_text", "qos_profile_yaml_of", "OK", "WARN", "ERROR", "STALE", "image_msg_from_bgr",
           "transform_stamped_msg", "marker_array_msg", "MARKER_NS", "FrameMessages"]

def stamp_ns(msg_or_header) -> int:
    """Integer nanoseconds of a message's header stamp (or of a Header / Time)."""
    h = getattr(msg_or_header, "header", msg_or_header)
    t = getattr(h, "stamp", h)
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def time_msg(ns: int):
    from builtin_interfaces.msg import Time

    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header_msg(ns: int, frame_id: str = ""):
    from std_msgs.msg import Header

    return Header(stamp=time_msg(ns), frame_id=str(frame_id))


# ---- images ----------------------------------------------------------------------
def gray_from_image_msg(msg) -> np.ndarray:
    """sensor_msgs/Image -> 2-D uint8/uint16 gray array (colour converted to luma).

    Raises
    ------
    InvalidImageError
        Unknown encoding, empty image, step shorter than a row, data shorter than
        ``step * height`` (the message says which).
    """
    data = msg.data
    if len(data) == 0:
        raise InvalidImageError(f"empty image ({msg.width}x{msg.height} {msg.encoding!r}, no data)")
    return image_from_buffer(data, width=int(msg.width), height=int(msg.height), encoding=str(msg.encoding),
                             step=int(msg.step), is_bigendian=bool(msg.is_bigendian))


def compressed_msg_from_gray(gray, stamp_ns_: int, frame_id: str = "camera", fmt: str = "png",
                             jpeg_quality: int = 95):
    """2-D uint8/uint16 array -> sensor_msgs/CompressedImage (``png`` lossless, or ``jpeg``)."""
    import cv2
    from sensor_msgs.msg import CompressedImage

    arr = np.ascontiguousarray(gray)
    if fmt not in ("png", "jpeg"):
        raise InvalidImageError(f"format must be png or jpeg, got {fmt!r}")
    ext, params = (".png", []) if fmt == "png" else (".jpg", [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    ok, buf = cv2.imencode(ext, arr, params)
    if not ok:
        raise InvalidImageError(f"OpenCV could not encode a {arr.shape} {arr.dtype} image as {fmt}")
    msg = CompressedImage()
    msg.header = header_msg(stamp_ns_, frame_id)
    msg.format = fmt
    msg.data = buf.tobytes()
    return msg


def image_msg_from_gray(gray, stamp_ns_: int, frame_id: str = "camera"):
    """2-D uint8/uint16 array -> sensor_msgs/Image (mono8 / mono16 little-endian)."""
    from sensor_msgs.msg import Image

    arr = np.asarray(gray)
    if arr.ndim != 2 or arr.dtype not in (np.uint8, np.uint16) or arr.size == 0:
        raise InvalidImageError(f"need a non-empty 2-D uint8/uint16 image, got shape {arr.shape} dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<") if arr.itemsize > 1 else arr.dtype)
    msg = Image()
    msg.header = header_msg(stamp_ns_, frame_id)
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = "mono8" if arr.dtype == np.uint8 else "mono16"
    msg.is_bigendian = 0
    msg.step = int(arr.shape[1] * arr.itemsize)
    msg.data = arr.tobytes()
    return msg


def image_msg_from_bgr(bgr, stamp_ns_: int, frame_id: str = "camera"):
    """(H, W, 3) uint8 BGR array -> sensor_msgs/Image ``bgr8`` (the overlay)."""
    from sensor_msgs.msg import Image

    arr = np.ascontiguousarray(bgr)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8 or arr.size == 0:
        raise InvalidImageError(f"need a non-empty (H, W, 3) uint8 image, got shape {arr.shape} dtype {arr.dtype}")
    msg = Image()
    msg.header = header_msg(stamp_ns_, frame_id)
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = "bgr8"
    msg.is_bigendian = 0
    msg.step = int(arr.shape[1] * 3)
    msg.data = arr.tobytes()
    return msg


# ---- camera info -----------------------------------------------------------------
def camera_model_from_info(msg) -> CameraModel:
    """sensor_msgs/CameraInfo -> CameraModel.

    Raises
    ------
    ParameterError
        Zero size, K of zeros or NaN, non-finite D, an unsupported distortion model.
    """
    if int(msg.width) <= 0 or int(msg.height) <= 0:
        raise ParameterError(f"CameraInfo with image size {msg.width}x{msg.height}")
    k = np.asarray(msg.k, dtype=np.float64)
    if not np.all(np.isfinite(k)) or not np.any(k):
        raise ParameterError(f"degenerate CameraInfo: K = {k.tolist()}")
    return CameraModel.from_camera_info(width=int(msg.width), height=int(msg.height), k=k,
                                        d=np.asarray(msg.d, dtype=np.float64), p=np.asarray(msg.p),
                                        distortion_model=str(msg.distortion_model))


def camera_info_msg(camera: CameraModel, stamp_ns_: int, frame_id: str = "camera"):
    """CameraModel -> sensor_msgs/CameraInfo (plumb_bob, R = I, P = [K | 0])."""
    from sensor_msgs.msg import CameraInfo

    k = camera.K
    p = np.zeros((3, 4))
    p[:, :3] = k
    msg = CameraInfo()
    msg.header = header_msg(stamp_ns_, frame_id)
    msg.width, msg.height = int(camera.width), int(camera.height)
    msg.distortion_model = "plumb_bob"
    msg.d = [float(v) for v in camera.D]
    msg.k = k.reshape(-1).tolist()
    msg.r = np.eye(3).reshape(-1).tolist()
    msg.p = p.reshape(-1).tolist()
    return msg


# ---- centroid clouds -------------------------------------------------------------
def pointcloud2_msg(ids, xy, area=None, xy_corrected=None, *, stamp_ns_: int, frame_id: str = "camera",
                    n=None, std_xy=None):
    """Centroids -> sensor_msgs/PointCloud2 with the package layout
    (:func:`vps_centroid.interfaces.pack_centroids`)."""
    from sensor_msgs.msg import PointCloud2, PointField

    data, fields, step = pack_centroids(ids, xy, area, xy_corrected, n=n, std_xy=std_xy)
    count = len(data) // step
    msg = PointCloud2()
    msg.header = header_msg(stamp_ns_, frame_id)
    msg.height, msg.width = 1, count
    msg.fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in fields]
    msg.is_bigendian = False
    msg.point_step, msg.row_step = step, step * count
    msg.data = data
    msg.is_dense = True
    return msg


def centroids_from_pointcloud2(msg):
    """sensor_msgs/PointCloud2 -> :class:`vps_centroid.interfaces.CentroidCloud`."""
    fields = [PointFieldSpec(f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields]
    return unpack_centroids(bytes(msg.data), fields=fields, point_step=int(msg.point_step), width=int(msg.width),
                            height=int(msg.height), is_bigendian=bool(msg.is_bigendian), stamp_ns=stamp_ns(msg),
                            frame_id=msg.header.frame_id)


# ---- poses -----------------------------------------------------------------------
def _pose(pose):
    from geometry_msgs.msg import Pose

    msg = Pose()
    _set_pose(msg.position, msg.orientation, pose)
    return msg


def pose_stamped_msg(pose, stamp_ns_: int, frame_id: str = "camera"):
    """vps_centroid.geometry.Pose (target in camera optical frame) -> PoseStamped."""
    from geometry_msgs.msg import PoseStamped

    return _fill_pose_stamped(PoseStamped(), pose, stamp_ns_, frame_id)


def pose_with_covariance_msg(pose, covariance, stamp_ns_: int, frame_id: str = "camera"):
    """Pose + (6, 6) covariance (x, y, z m; rotations about x, y, z rad) ->
    PoseWithCovarianceStamped."""
    from geometry_msgs.msg import PoseWithCovariance, PoseWithCovarianceStamped

    cov = np.asarray(covariance, dtype=np.float64)
    if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
        raise ParameterError(f"pose covariance must be a finite (6, 6) array, got shape {cov.shape}")
    return PoseWithCovarianceStamped(header=header_msg(stamp_ns_, frame_id),
                                     pose=PoseWithCovariance(pose=_pose(pose), covariance=cov.reshape(-1).tolist()))


def transform_stamped_msg(pose, stamp_ns_: int, parent_frame: str, child_frame: str):
    """vps_centroid.geometry.Pose (``child_frame`` in ``parent_frame``) ->
    geometry_msgs/TransformStamped: the transform that maps child-frame coordinates into the
    parent frame, as TF means it (here: target frame in the camera's optical frame)."""
    from geometry_msgs.msg import TransformStamped

    return _fill_transform_stamped(TransformStamped(), pose, stamp_ns_, parent_frame, child_frame)


#: namespace of the target's markers
MARKER_NS = "vps_target"


def marker_array_msg(target, pose, stamp_ns_: int, frame_id: str, *, lifetime_s: float = 1.0,
                     plate_thickness_m: float = 0.001):
    """The target in 3D as visualization_msgs/MarkerArray, in ``frame_id`` (the camera's
    optical frame), posed by ``pose``:

    id 0  CUBE         the plate: (cols + 1) x (rows + 1) pitches, ``plate_thickness_m``
                       thick, its front face in the target's z = 0 plane
    id 1  SPHERE_LIST  the circles: one sphere of the circle's diameter at each centre
                       (target frame, :meth:`vps_centroid.target.Target.points`)

    Both expire after ``lifetime_s`` (so a lost target disappears).
    """
    return _fill_markers(_target_markers(target, lifetime_s, plate_thickness_m), pose, stamp_ns_, frame_id,
                         plate_thickness_m)


def _target_markers(target, lifetime_s: float, plate_thickness_m: float):
    """:func:`marker_array_msg`'s parts that depend on the target alone (all but headers and poses)."""
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Point, Vector3
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    life = Duration(sec=int(lifetime_s), nanosec=int(round((lifetime_s % 1.0) * 1e9)))
    pts = np.asarray(target.points(), dtype=np.float64)
    span = pts.max(axis=0) - pts.min(axis=0) if len(pts) else np.zeros(3)
    plate = Marker(ns=MARKER_NS, id=0, type=Marker.CUBE, action=Marker.ADD, lifetime=life)
    plate.scale = Vector3(x=float(span[0] + 2 * target.pitch_m), y=float(span[1] + 2 * target.pitch_m),
                          z=float(plate_thickness_m))
    bright = target.polarity == "bright"
    plate.color = ColorRGBA(r=0.1, g=0.1, b=0.1, a=1.0) if bright else ColorRGBA(r=0.9, g=0.9, b=0.9, a=1.0)
    circles = Marker(ns=MARKER_NS, id=1, type=Marker.SPHERE_LIST, action=Marker.ADD, lifetime=life)
    d = float(2 * target.radius_m)
    circles.scale = Vector3(x=d, y=d, z=d)
    circles.color = ColorRGBA(r=0.95, g=0.95, b=0.95, a=1.0) if bright else ColorRGBA(r=0.05, g=0.05, b=0.05, a=1.0)
    circles.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts]
    return MarkerArray(markers=[plate, circles])


def _fill_markers(msg, pose, stamp_ns_: int, frame_id: str, plate_thickness_m: float):
    """Headers and poses of :func:`_target_markers`' message, in place; returns it."""
    plate, circles = msg.markers
    for marker in (plate, circles):
        _set_header(marker.header, stamp_ns_, frame_id)
    _set_pose(circles.pose.position, circles.pose.orientation, pose)
    _set_pose(plate.pose.position, plate.pose.orientation, pose)
    # the cube is centred on its pose: shift it back by half its thickness along target z
    centre = pose.apply(np.array([[0.0, 0.0, plate_thickness_m / 2]]))[0]
    plate.pose.position.x, plate.pose.position.y, plate.pose.position.z = (float(c) for c in centre)
    return msg


# ---- reused per-frame messages ---------------------------------------------------
class FrameMessages:
    """The per-frame messages of ``centroid_node`` (PointCloud2 centroids, PoseStamped,
    TransformStamped, MarkerArray), built once and refilled each frame: the same messages as
    :func:`pointcloud2_msg`, :func:`pose_stamped_msg`, :func:`transform_stamped_msg` and
    :func:`marker_array_msg` give
    (tested field by field), without constructing a dozen message objects per frame. The cloud's
    points are packed into a preallocated structured buffer (grown when a frame has more).

    A message returned here is refilled by the next call: publish it (rclpy serializes at once),
    do not keep it.
    """

    def __init__(self):
        from geometry_msgs.msg import PoseStamped, TransformStamped
        from sensor_msgs.msg import PointCloud2, PointField

        self._cloud = PointCloud2()
        self._cloud.fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
                              for f in CENTROID_FIELDS]
        self._cloud.height = 1
        self._cloud.is_bigendian = False
        self._cloud.point_step = CENTROID_POINT_STEP
        self._cloud.is_dense = True
        self._points = np.zeros(64, centroid_dtype())
        self._pose = PoseStamped()
        self._transform = TransformStamped()
        self._markers = None               # (target, MarkerArray): rebuilt when the target changes

    def centroids(self, ids, xy, area, xy_corrected, stamp_ns_: int, frame_id: str):
        """The per-frame cloud (:func:`pointcloud2_msg` without ``n``/``std_xy``)."""
        if len(ids) > len(self._points):
            self._points = np.zeros(2 * len(ids), centroid_dtype())
        data, _, step = pack_centroids(ids, xy, area, xy_corrected, out=self._points)
        msg = self._cloud
        _set_header(msg.header, stamp_ns_, frame_id)
        count = len(data) // step
        msg.width, msg.row_step = count, step * count
        msg.data = data
        return msg

    def pose_stamped(self, pose, stamp_ns_: int, frame_id: str):
        """:func:`pose_stamped_msg`."""
        return _fill_pose_stamped(self._pose, pose, stamp_ns_, frame_id)

    def transform_stamped(self, pose, stamp_ns_: int, parent_frame: str, child_frame: str):
        """:func:`transform_stamped_msg`."""
        return _fill_transform_stamped(self._transform, pose, stamp_ns_, parent_frame, child_frame)

    def markers(self, target, pose, stamp_ns_: int, frame_id: str):
        """:func:`marker_array_msg` with its defaults; the target's part (the plate's size, the
        circles' points) is built once per target."""
        if self._markers is None or self._markers[0] is not target:
            self._markers = (target, _target_markers(target, 1.0, 0.001))
        return _fill_markers(self._markers[1], pose, stamp_ns_, frame_id, 0.001)


def _fill_pose_stamped(msg, pose, stamp_ns_: int, frame_id: str):
    _set_header(msg.header, stamp_ns_, frame_id)
    _set_pose(msg.pose.position, msg.pose.orientation, pose)
    return msg


def _fill_transform_stamped(msg, pose, stamp_ns_: int, parent_frame: str, child_frame: str):
    _set_header(msg.header, stamp_ns_, parent_frame)
    msg.child_frame_id = str(child_frame)
    _set_pose(msg.transform.translation, msg.transform.rotation, pose)
    return msg


def _set_header(header, ns: int, frame_id: str) -> None:
    ns = int(ns)
    header.stamp.sec, header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    header.frame_id = str(frame_id)


def _set_pose(position, orientation, pose) -> None:
    t = pose.translation_m
    q = pose.quaternion
    position.x, position.y, position.z = float(t[0]), float(t[1]), float(t[2])
    orientation.x, orientation.y, orientation.z, orientation.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])


# ---- diagnostics -----------------------------------------------------------------
def diagnostic_array_msg(statuses, stamp_ns_: int):
    """DiagnosticStatusSpec items (:mod:`vps_centroid.interfaces`) -> DiagnosticArray.

    ``DiagnosticStatus.level`` is a byte in rclpy: it is set as ``bytes([level])``.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    out = DiagnosticArray(header=header_msg(stamp_ns_))
    for s in statuses:
        out.status.append(DiagnosticStatus(level=bytes([int(s.level)]), name=s.name, message=s.message,
                                           hardware_id=s.hardware_id,
                                           values=[KeyValue(key=k, value=v) for k, v in s.values]))
    return out


# ---- graph info for recordings ---------------------------------------------------
TypeHashText = str


def type_hash_text(type_hash) -> TypeHashText:
    """rclpy TypeHash -> ``RIHS01_<hex>`` ('' when unknown)."""
    if type_hash is None:
        return ""
    value = bytes(getattr(type_hash, "value", b""))
    version = int(getattr(type_hash, "version", 0))
    if version != 1 or not any(value):
        return ""
    return f"RIHS01_{value.hex()}"


def _duration(d) -> dict:
    ns = int(getattr(d, "nanoseconds", 0))
    if ns <= 0 or ns >= 9223372036854775807:
        return {"sec": 9223372036, "nsec": 854775807}
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile_yaml_of(profiles) -> str:
    """rclpy QoSProfile list (the publishers' offered QoS) -> rosbag2's YAML string."""
    import yaml

    def name(policy) -> str:
        return getattr(policy, "name", str(policy)).lower()

    items = []
    for p in profiles:
        items.append({
            "history": name(p.history), "depth": int(p.depth), "reliability": name(p.reliability),
            "durability": name(p.durability), "deadline": _duration(p.deadline), "lifespan": _duration(p.lifespan),
            "liveliness": name(p.liveliness), "liveliness_lease_duration": _duration(p.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(p.avoid_ros_namespace_conventions),
        })
    return yaml.safe_dump(items, default_flow_style=False, sort_keys=False).strip() if items else ""
