"""Recordings of a simulated robot carrying the camera (:mod:`vps_centroid.sim.robot`), written
with the package's MCAP writer, and the stations a verification reads back from a recording.

Topics written (frame_id ``camera`` for the camera, ``base`` for the robot):

``/camera/image_raw``, ``/camera/camera_info``   as ``vps_analysis simulate`` writes them
``/robot/tool_pose``        geometry_msgs/msg/PoseStamped, the robot's *reported* base_T_wrist,
                            twice per image (a third of a frame before and after it), so a
                            reader interpolates it to the image stamp
``/robot/joint_states``     sensor_msgs/msg/JointState, the commanded joint angles (rad)
``/ground_truth/robot_pose``  geometry_msgs/msg/PoseStamped, where the wrist really was
``/ground_truth/pose``      geometry_msgs/msg/PoseStamped, target in the camera optical frame

The analysis never reads ``/ground_truth/*`` (DESIGN.md). Each station is ``frames_per_station``
images with the robot at rest; the move between stations takes no time.
"""
from __future__ import annotations

import sys

import numpy as np

from vps_centroid.errors import RecordingError
from vps_centroid.geometry import Pose

__all__ = ["ROBOT_TOPIC", "JOINT_TOPIC", "write_robot_recording", "read_robot_poses", "read_joint_states"]

ROBOT_TOPIC = "/robot/tool_pose"
JOINT_TOPIC = "/robot/joint_states"
TRUTH_ROBOT = "/ground_truth/robot_pose"
TRUTH_POSE = "/ground_truth/pose"
START_NS = 1_700_000_000_000_000_000


def write_robot_recording(path, motion, camera, target, *, frames_per_station: int = 16, fps: float = 15.0,
                          effects=(), seed: int = 0, supersample: int = 8, progress: bool = False) -> dict:
    """Render ``motion`` (:class:`vps_centroid.sim.robot.RobotMotion`) and write the MCAP.

    Returns a summary (frames, stations, topics)."""
    from vps_centroid.sim.scene import Scene
    from vps_centroid.sim.simulator import Simulator

    from .bag import BagWriter, camera_info_msg, image_msg, pose_stamped
    from .bag.messages import header, typestore

    if frames_per_station < 2:
        raise RecordingError(f"frames_per_station must be >= 2, got {frames_per_station}")
    poses = []
    for c in motion.camera_poses:
        poses.extend([c] * frames_per_station)
    sim = Simulator(Scene(camera, target, tuple(poses), fps=fps, supersample=supersample), list(effects), seed=seed)
    js = typestore().types["sensor_msgs/msg/JointState"]
    period = 1e9 / fps
    n = len(poses)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n, unit="frame", file=sys.stderr, disable=None, desc="render")
    with BagWriter(path) as bag:
        for t, ty in (("/camera/image_raw", "sensor_msgs/msg/Image"), ("/camera/camera_info", "sensor_msgs/msg/CameraInfo"),
                      (ROBOT_TOPIC, "geometry_msgs/msg/PoseStamped"), (JOINT_TOPIC, "sensor_msgs/msg/JointState"),
                      (TRUTH_ROBOT, "geometry_msgs/msg/PoseStamped"), (TRUTH_POSE, "geometry_msgs/msg/PoseStamped")):
            bag.add_topic(t, ty)
        for frame in sim.run(n):
            k = frame.index // frames_per_station
            t = START_NS + int(round(frame.index * period))
            for dt in (-period / 3, period / 3):
                ts = t + int(round(dt))
                bag.write(ROBOT_TOPIC, ts, pose_stamped(motion.commanded[k], ts, "base"))
                bag.write(JOINT_TOPIC, ts, js(header=header(ts, "base"), name=[f"joint_{j + 1}" for j in
                                                                                range(motion.joints_rad.shape[1])],
                                              position=np.asarray(motion.joints_rad[k], np.float64),
                                              velocity=np.zeros(0), effort=np.zeros(0)))
            bag.write("/camera/image_raw", t, image_msg(frame.image, t))
            bag.write("/camera/camera_info", t, camera_info_msg(camera, t))
            bag.write(TRUTH_ROBOT, t, pose_stamped(motion.actual[k], t, "base"))
            bag.write(TRUTH_POSE, t, pose_stamped(frame.pose, t))
            if bar is not None:
                bar.update(1)
        topics = bag.topics
    if bar is not None:
        bar.close()
    return {"out": str(path), "frames": n, "stations": len(motion.commanded), "topics": topics}


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_robot_poses(bag, topic: str = ROBOT_TOPIC):
    """(stamps (P,) int ns ascending, list of P Pose) of a PoseStamped topic."""
    name = bag.topic_of_type("geometry_msgs/msg/PoseStamped", topic)
    stamps, poses = [], []
    for rec in bag.messages([name]):
        m = rec.msg
        p, q = m.pose.position, m.pose.orientation
        stamps.append(_stamp(m))
        poses.append(Pose.from_quaternion([q.x, q.y, q.z, q.w], [p.x, p.y, p.z]))
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps, np.int64)[order], [poses[k] for k in order]


def read_joint_states(bag, topic: str = JOINT_TOPIC):
    """(stamps (P,) int ns, positions (P, J) rad) or None when the topic is absent."""
    if topic not in bag.topics and "/" + topic.lstrip("/") not in bag.topics:
        return None
    stamps, pos = [], []
    for rec in bag.messages([bag.topic_of_type("sensor_msgs/msg/JointState", topic)]):
        stamps.append(_stamp(rec.msg))
        pos.append(np.asarray(rec.msg.position, np.float64))
    if not pos:
        return None
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps, np.int64)[order], np.array(pos)[order]
