"""Node ``verify_node``: the wrist camera's measurement of the robot's tool pose, live.

``ros2 run vps_centroid verify_node --ros-args -p handeye_file:=he.json
-r robot/tool_pose:=/my_robot/tool_pose``

Subscribes ``robot/tool_pose`` (geometry_msgs/PoseStamped: the robot's reported
base_T_wrist) and ``pose`` (geometry_msgs/PoseStamped: the target in the camera optical
frame, as ``centroid_node`` publishes it, stamped with its image). Publishes, reliable
depth 10, stamped with the image:

``tool_pose_measured``   PoseStamped in ``base_frame``: base_T_wrist from the camera and the
                         hand-eye transforms (``vps_analysis handeye --json``)
``tool_pose_deviation``  PoseStamped in ``base_frame``: position = measured - reported (m, base
                         axes), orientation = the rotation ``R_measured R_reported^T``; the
                         reported pose interpolated to the image stamp
``/diagnostics``         DiagnosticArray: counts, the last deviation, rejections with reasons

A camera pose newer than the last robot pose waits for the next one (a short queue); camera
poses the robot's stamps cannot bracket are rejected with the reason, counted, reported.
The core is :class:`vps_centroid.verify.LiveVerifier` (also used offline).
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from vps_centroid.errors import ParameterError
from vps_centroid.geometry import Pose
from vps_centroid.handeye import exp_rotation, load_handeye
from vps_centroid.interfaces import DiagnosticStatusSpec
from vps_centroid.verify import LiveVerifier

from . import convert
from .spin import spin_node

__all__ = ["VerifyNode", "pose_from_msg", "deviation_pose", "main"]

OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
DIAG_NAME = "vps_centroid: verify_node"


def pose_from_msg(msg) -> Pose:
    """geometry_msgs/Pose (or PoseStamped) -> Pose; ParameterError for a non-finite one or a
    quaternion far from unit."""
    p = getattr(msg, "pose", msg)
    q = np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w], dtype=np.float64)
    t = np.array([p.position.x, p.position.y, p.position.z], dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))) or abs(n - 1.0) > 1e-3:
        raise ParameterError(f"pose is not finite or its quaternion is not unit (|q| = {n:.6g})")
    return Pose.from_quaternion(q / n, t)


def deviation_pose(position_error_m, rotation_error_rad) -> Pose:
    """The deviation as a Pose (translation = position error, rotation = exp of the error)."""
    return Pose(exp_rotation(rotation_error_rad), position_error_m)


class VerifyNode(Node):
    def __init__(self, **kw):
        super().__init__("verify_node", **kw)
        from diagnostic_msgs.msg import DiagnosticArray

        self.declare_parameter("handeye_file", "")
        self.declare_parameter("base_frame", "base")
        self.declare_parameter("max_gap_s", 0.2)
        self.declare_parameter("diagnostics_period_s", 1.0)
        path = self.get_parameter("handeye_file").value
        if not path:
            raise ParameterError("handeye_file is required (the JSON of vps_analysis handeye --json)")
        he = load_handeye(path)
        gap = float(self.get_parameter("max_gap_s").value)
        if not (math.isfinite(gap) and gap > 0):
            raise ParameterError(f"max_gap_s must be > 0 s, got {gap!r}")
        self.verifier = LiveVerifier(he.x, he.y, mount=he.mount, max_gap_ns=int(gap * 1e9))
        self.base_frame = str(self.get_parameter("base_frame").value)
        self.pub_measured = self.create_publisher(PoseStamped, "tool_pose_measured", OUTPUT_QOS)
        self.pub_deviation = self.create_publisher(PoseStamped, "tool_pose_deviation", OUTPUT_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", OUTPUT_QOS)
        self.create_subscription(PoseStamped, "robot/tool_pose", self._on_robot, 50)
        self.create_subscription(PoseStamped, "pose", self._on_camera, 50)
        self.counts = {"robot_poses": 0, "camera_poses": 0, "published": 0, "bad_messages": 0}
        self.last = None
        self.create_timer(float(self.get_parameter("diagnostics_period_s").value), self._publish_diagnostics)

    def _on_robot(self, msg) -> None:
        try:
            pose = pose_from_msg(msg)
        except ParameterError as exc:
            self._bad(f"robot pose: {exc}")
            return
        self.counts["robot_poses"] += 1
        for d in self.verifier.add_robot(convert.stamp_ns(msg), pose):
            self._publish(d)

    def _on_camera(self, msg) -> None:
        try:
            pose = pose_from_msg(msg)
        except ParameterError as exc:
            self._bad(f"camera pose: {exc}")
            return
        self.counts["camera_poses"] += 1
        d = self.verifier.add_camera(convert.stamp_ns(msg), pose)
        if d is not None and not isinstance(d, str):
            self._publish(d)

    def _bad(self, reason: str) -> None:
        self.counts["bad_messages"] += 1
        self.verifier.reject(reason)

    def _publish(self, d) -> None:
        self.pub_measured.publish(convert.pose_stamped_msg(d.measured, d.stamp_ns, self.base_frame))
        self.pub_deviation.publish(convert.pose_stamped_msg(deviation_pose(d.position_error_m, d.rotation_error_rad),
                                                            d.stamp_ns, self.base_frame))
        self.counts["published"] += 1
        self.last = d

    def diagnostic_status(self) -> DiagnosticStatusSpec:
        vals = dict(self.counts)
        for k, v in self.verifier.rejected.items():
            vals[f"rejected: {k}"] = v
        if self.last is not None:
            vals["last_position_deviation_mm"] = f"{1e3 * np.linalg.norm(self.last.position_error_m):.4f}"
            vals["last_rotation_deviation_deg"] = f"{math.degrees(np.linalg.norm(self.last.rotation_error_rad)):.5f}"
        level, message = 0, "ok"
        if self.counts["published"] == 0:
            level, message = 1, ("no deviation yet: " + (", ".join(self.verifier.rejected) or
                                                         "waiting for robot and camera poses"))
        return DiagnosticStatusSpec(DIAG_NAME, level, message, "", vals)

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.pub_diag.publish(convert.diagnostic_array_msg([self.diagnostic_status()], now))


def main(args=None) -> int:
    return spin_node(VerifyNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
