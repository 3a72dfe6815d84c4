"""``centroid_node``'s outputs for people and for TF: ``~/overlay``, ``markers``,
``target_transform`` (and TF), kept out of the node's frame loop file.

``~/overlay``          sensor_msgs/Image bgr8: the frame with the identified circles, their ids
                       and the target's axes (x red, y green, z blue) drawn on it
                       (:func:`vps_centroid.overlay.draw_overlay`); at most ``overlay_rate_hz``,
                       and drawn only while someone subscribes (``get_subscription_count``)
``markers``            visualization_msgs/MarkerArray: the plate and its circles in 3D
                       (:func:`vps_centroid.ros.convert.marker_array_msg`), every frame with a pose
                       or at most ``markers_rate_hz``; built only while subscribed (the target's
                       part once per target, the poses each time)
``target_transform``   geometry_msgs/TransformStamped: ``target_frame`` in ``camera_frame``,
                       every frame with a pose (built only while subscribed); also broadcast on
                       ``/tf`` where ``tf2_ros`` imports (an apt-installed ROS) and ``publish_tf`` is true

Frames (REP 103 / 105): the pose is the target in the camera's *optical* frame (x right,
y down, z forward), so ``camera_frame`` must name that frame; by default it is the
image's ``header.frame_id``, which REP 103 asks camera drivers to set to the optical
frame (conventionally ``..._optical_frame``). Stamps are the image's.

Parameters: :data:`OUTPUT_PARAMETERS` (declared on the node beside its own).
"""
from __future__ import annotations

import math
import time

import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from vps_centroid.overlay import draw_overlay

from . import convert
from .params import Spec, declare_all, values_of

__all__ = ["OUTPUT_PARAMETERS", "NodeOutputs", "tf_broadcaster_class"]

OUTPUT_PARAMETERS = (
    Spec("overlay_rate_hz", 5.0, "largest rate of ~/overlay (Hz); 0: no overlay. Drawn only while subscribed",
         range=(0.0, 1000.0)),
    Spec("overlay_ids", True, "write the feature ids on ~/overlay"),
    Spec("axis_length_m", 0.0, "length of the pose axes on ~/overlay (m); 0: half the target's width",
         range=(0.0, 100.0)),
    Spec("camera_frame", "", "TF frame of the pose: the camera's optical frame (REP 103); empty: the image's "
         "header.frame_id"),
    Spec("target_frame", "target", "TF child frame of target_transform (the target's frame)"),
    Spec("publish_tf", True, "also broadcast target_transform on /tf (where tf2_ros is installed)"),
    Spec("markers", True, "publish the target as a MarkerArray on 'markers'"),
    Spec("markers_rate_hz", 0.0, "largest rate of 'markers' (Hz); 0: every frame with a pose", range=(0.0, 1000.0)),
)
_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)


def tf_broadcaster_class():
    """tf2_ros.TransformBroadcaster, or None where tf2_ros is not installed (pip-installed ROS)."""
    try:
        from tf2_ros import TransformBroadcaster
    except ImportError:
        return None
    return TransformBroadcaster


class NodeOutputs:
    """The extra publishers of a node; :meth:`publish` is called once per processed frame."""

    def __init__(self, node):
        from geometry_msgs.msg import TransformStamped
        from sensor_msgs.msg import Image
        from visualization_msgs.msg import MarkerArray

        declare_all(node, OUTPUT_PARAMETERS)
        self._node = node
        self.pub_overlay = node.create_publisher(Image, "~/overlay", _QOS)
        self.pub_markers = node.create_publisher(MarkerArray, "markers", _QOS)
        self.pub_transform = node.create_publisher(TransformStamped, "target_transform", _QOS)
        tf = tf_broadcaster_class()
        self.tf = tf(node) if tf is not None else None
        self.overlays = 0
        self.overlay_s = 0.0                 # CPU time spent drawing and publishing overlays
        self._last_overlay = -math.inf
        self._last_markers = -math.inf
        self._messages = convert.FrameMessages()   # target_transform, refilled each frame
        self.reload()

    def reload(self, changes=()) -> None:
        """Take the (changed) parameter values."""
        self.values = values_of(self._node, OUTPUT_PARAMETERS, changes)

    def _markers_due(self) -> bool:
        rate = float(self.values["markers_rate_hz"])
        now = time.monotonic()
        if rate > 0 and now - self._last_markers < 1.0 / rate:
            return False
        self._last_markers = now
        return True

    def wants_overlay(self) -> bool:
        """Someone subscribes to ~/overlay and the rate limit lets the next one through."""
        rate = float(self.values["overlay_rate_hz"])
        if rate <= 0 or self.pub_overlay.get_subscription_count() == 0:
            return False
        return time.monotonic() - self._last_overlay >= 1.0 / rate

    def publish(self, *, gray, stamp_ns: int, frame_id: str, target, ids, xy, area, camera, pose) -> None:
        """One frame's outputs (``pose`` None: overlay only)."""
        v = self.values
        cam_frame = v["camera_frame"] or frame_id
        if pose is not None:
            send_tf = self.tf is not None and v["publish_tf"]
            listened = self.pub_transform.get_subscription_count() > 0
            if listened or send_tf:                  # built only for a listener (or for TF)
                t = self._messages.transform_stamped(pose, stamp_ns, cam_frame, v["target_frame"])
                if listened:
                    self.pub_transform.publish(t)
                if send_tf:
                    self.tf.sendTransform(t)
            if v["markers"] and self.pub_markers.get_subscription_count() > 0 and self._markers_due():
                self.pub_markers.publish(self._messages.markers(target, pose, stamp_ns, cam_frame))
        if self.wants_overlay():
            t0 = time.process_time()
            self._last_overlay = time.monotonic()
            area = np.asarray(area, dtype=np.float64)
            length = float(v["axis_length_m"]) or 0.5 * target.pitch_m * max(target.cols - 1, 1)
            img = draw_overlay(gray, ids, xy, radius_px=np.sqrt(np.maximum(area, 0.0) / np.pi), camera=camera,
                               pose=pose, axis_length_m=length, label_ids=bool(v["overlay_ids"]))
            self.pub_overlay.publish(convert.image_msg_from_bgr(img, stamp_ns, frame_id))
            self.overlays += 1
            self.overlay_s += time.process_time() - t0
