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
                          effects=(), seed: int = 0, supersample: int = 8, progress: bool = False,
                          tf: bool = False) -> dict:
    """Render ``motion`` (:class:`vps_centroid.sim.robot.RobotMotion`) and write the MCAP.

    With ``tf`` the reported pose is also on ``/tf`` as two links, base -> shoulder (fixed,
    0.1 m up) and shoulder -> tool0, as a robot driver would publish it.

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
        if tf:
            bag.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        for frame in sim.run(n):
            k = frame.index // frames_per_station
            t = START_NS + int(round(frame.index * period))
            for dt in (-period / 3, period / 3):
                ts = t + int(round(dt))
                bag.write(ROBOT_TOPIC, ts, pose_stamped(motion.commanded[k], ts, "base"))
                if tf:
                    bag.write("/tf", ts, _tf_message(motion.commanded[k], ts))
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


def _tf_message(base_T_tool: Pose, stamp_ns: int):
    from .bag.messages import header, typestore

    t = typestore().types
    up = Pose(np.eye(3), [0.0, 0.0, 0.1])
    rest = Pose(up.rotation.T, -up.translation_m).compose(base_T_tool)

    def tr(parent, child, p):
        q, v = p.quaternion, p.translation_m
        return t["geometry_msgs/msg/TransformStamped"](
            header=header(stamp_ns, parent), child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2])),
                rotation=t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))
    return t["tf2_msgs/msg/TFMessage"](transforms=[tr("base", "shoulder", up), tr("shoulder", "tool0", rest)])


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_robot_poses(bag, topic: str = ROBOT_TOPIC, *, tf_frames: tuple[str, str] | None = None):
    """(stamps (P,) int ns ascending, list of P Pose) of the robot's base_T_wrist.

    ``topic`` is a geometry_msgs/PoseStamped topic, or a tf2_msgs/TFMessage topic (``/tf``)
    with ``tf_frames = (base, wrist)``: the chain from ``base`` to ``wrist`` is composed from
    the latest transform of every link each time a message updates one of its links (TF is
    read from recordings where it is present; tf2_ros itself is not needed).
    """
    name = bag._resolve(topic)
    msgtype = bag.topics[name]
    if msgtype == "tf2_msgs/msg/TFMessage":
        if tf_frames is None:
            raise RecordingError(f"{name} is TF: give the base and wrist frames (--tf-frames base,tool0)")
        return _read_tf_chain(bag, name, *tf_frames)
    name = bag.topic_of_type("geometry_msgs/msg/PoseStamped", topic)
    stamps, poses = [], []
    for rec in bag.messages([name]):
        m = rec.msg
        p, q = m.pose.position, m.pose.orientation
        stamps.append(_stamp(m))
        poses.append(Pose.from_quaternion([q.x, q.y, q.z, q.w], [p.x, p.y, p.z]))
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps, np.int64)[order], [poses[k] for k in order]


def _read_tf_chain(bag, name: str, base: str, wrist: str):
    links: dict[str, tuple[str, Pose, int]] = {}          # child -> (parent, parent_T_child, stamp)
    stamps, poses = [], []
    base, wrist = base.lstrip("/"), wrist.lstrip("/")
    for rec in bag.messages([name]):
        touched = False
        for tr in rec.msg.transforms:
            t, q = tr.transform.translation, tr.transform.rotation
            child, parent = tr.child_frame_id.lstrip("/"), tr.header.frame_id.lstrip("/")
            links[child] = (parent, Pose.from_quaternion([q.x, q.y, q.z, q.w], [t.x, t.y, t.z]), _stamp(tr))
            touched = True
        if not touched:
            continue
        frame, pose, newest, seen = wrist, Pose(np.eye(3), np.zeros(3)), 0, set()
        while frame != base and frame in links and frame not in seen:
            seen.add(frame)
            parent, p_T_c, st = links[frame]
            pose = p_T_c.compose(pose)
            newest = max(newest, st)
            frame = parent
        if frame == base and (not stamps or newest > stamps[-1]):
            stamps.append(newest)
            poses.append(pose)
    if not poses:
        raise RecordingError(f"{name}: no TF chain from {base!r} to {wrist!r} (frames seen: {sorted(links)})")
    return np.asarray(stamps, np.int64), poses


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
