"""Node ``synthetic_camera``: Image + CameraInfo from the simulator, at the camera rate.

``ros2 run vps_centroid synthetic_camera --ros-args -p preset:=camera_sync``

Publishes ``camera/image_raw`` (mono8 or mono16) and ``camera/camera_info`` (the camera
*model*, plumb_bob; a ``lens_distortion`` effect is the true lens and is not in it), both
with the same header: the acquisition time of the frame (the ROS clock when the frame is
taken, before it is rendered) and ``frame_id``. Frames come from
:class:`vps_centroid.sim.Simulator` — the same scene, effects and seed semantics as
``vps_analysis simulate`` (both build it with :mod:`vps_centroid.sim.build`), so a live run and a
simulated recording of the same parameters see the same camera.

With no parameters it shows the packaged default target front-on at 0.5 m, circles of
15 px radius on a 640 x 480 image at 15 frames/s, exactly what ``centroid_node`` expects
by default (same target, same topics).

Parameters: :data:`CAMERA_PARAMETERS`. ``max_rate`` publishes as fast as possible (for
benchmarks); with ``pool_frames`` > 0 it renders that many frames once and cycles them
with fresh stamps, so the publisher is not limited by the renderer. Pose, preset, effects
and target can be changed at run time (the new scene is built first; an invalid one is
refused with the reason and the old one kept): a changed pose is a moving target.
"""
from __future__ import annotations

import math

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from vps_centroid.errors import ParameterError, VpsError
from vps_centroid.sim.build import SceneOptions, build_effects, build_scene, check_fits
from vps_centroid.sim.presets import PRESETS
from vps_centroid.sim.simulator import Simulator

from . import convert
from .params import RELIABILITIES, Spec, declare_all, values_of
from .spin import spin_node

__all__ = ["SyntheticCamera", "CAMERA_PARAMETERS", "simulator_from_values", "main"]

#: frames per simulator run; the next run continues with seed + k (the simulator precomputes
#: per-run arrays, so an endless stream is made of long runs)
CHUNK_FRAMES = 100_000

CAMERA_PARAMETERS = (
    Spec("preset", "ideal", "video configuration of the paper (Fig. 4)", choices=PRESETS),
    Spec("effects", [""], "effects added to or changed in the preset: 'NAME:param=value,...'; "
         "'NAME:off' removes one (as vps_analysis simulate --effect)"),
    Spec("seed", 0, "master seed of the simulator", range=(0, 2 ** 62)),
    Spec("target_file", "", "target YAML; empty: the packaged 6 x 6 (centroid_node's default)"),
    Spec("width", 640, "image width (px)", range=(8, 16384)),
    Spec("height", 480, "image height (px)", range=(8, 16384)),
    Spec("radius_px", 15.0, "circle radius in the image front-on at distance_m (sets the focal length, px)",
         range=(0.5, 1000.0)),
    Spec("distance_m", 0.5, "target distance (m)", range=(0.01, 100.0)),
    Spec("tilt_deg", 0.0, "target tilt (deg)", range=(-80.0, 80.0)),
    Spec("tilt_axis", "y", "target-frame axis of the tilt", choices=("x", "y")),
    Spec("blur_px", 0.0, "optical blur: Gaussian PSF sigma (px) before pixel sampling; 0: sharp (the presets "
         "are tuned sharp)", range=(0.0, 5.0)),
    Spec("offset_px", [0.0, 0.0], "image offset of the target (dx, dy px): its sub-pixel placement"),
    Spec("stage_step_mm", 0.0, "move the target along camera x by this step every frames_per_step frames "
         "(a translation stage, section 3.3); 0: stationary", range=(-100.0, 100.0)),
    Spec("frames_per_step", 50, "frames per stage position", range=(1, 1000000)),
    Spec("stage_steps", 10, "stage positions before the motion repeats", range=(1, 100000)),
    Spec("fps", 15.0, "frame rate (Hz); 15 as in the paper", range=(0.01, 1000.0), read_only=True),
    Spec("max_rate", False, "publish as fast as possible (benchmarks) instead of at fps", read_only=True),
    Spec("pool_frames", 0, "with max_rate: render this many frames once and cycle them (0: render each)",
         range=(0, 10000), read_only=True),
    Spec("frames", 0, "stop publishing after this many frames (0: endless)", range=(0, 2 ** 62), read_only=True),
    Spec("encoding", "mono8", "image encoding", choices=("mono8", "mono16")),
    Spec("frame_id", "camera", "header frame_id of image and camera_info"),
    Spec("reliability", "reliable", "QoS reliability of the publishers (reliable matches every subscriber)",
         read_only=True, choices=RELIABILITIES),
    Spec("depth", 2, "QoS depth (KEEP_LAST) of the publishers", range=(1, 100), read_only=True),
    Spec("robot_program", "", "'' (off), 'verification' or 'calibration': the camera rides a simulated UR5 "
         "(vps_centroid.sim.robot.program_motion) through the program, once, and the node publishes the "
         "robot's reported pose on robot/tool_pose (PoseStamped in 'base', stamped with each image)",
         choices=("", "verification", "calibration"), read_only=True),
    Spec("robot_frames_per_station", 30, "images at each station of the robot program", range=(1, 1000000),
         read_only=True),
    Spec("robot_joint_offset_deg", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "the true arm's joint zero errors (deg, "
         "joints 0-5): what the verification should find", read_only=True),
)

_SCENE_KEYS = ("preset", "effects", "seed", "target_file", "width", "height", "radius_px", "distance_m",
               "tilt_deg", "tilt_axis", "blur_px", "offset_px", "stage_step_mm", "frames_per_step", "stage_steps",
               "encoding")


def simulator_from_values(values: dict, *, seed_offset: int = 0) -> Simulator:
    """Parameter values -> Simulator (raises ParameterError/TargetError with the reason)."""
    off = list(values["offset_px"])
    if len(off) != 2 or not all(math.isfinite(float(v)) for v in off):
        raise ParameterError(f"offset_px must be two finite numbers (dx, dy px), got {off!r}")
    step = float(values["stage_step_mm"])
    scene = build_scene(SceneOptions(
        target_file=values["target_file"] or None, radius_px=float(values["radius_px"]),
        distance_m=float(values["distance_m"]), width=int(values["width"]), height=int(values["height"]),
        offset_px=(float(off[0]), float(off[1])), tilt_deg=float(values["tilt_deg"]), tilt_axis=values["tilt_axis"],
        frames_per_step=int(values["frames_per_step"]), stage_step_mm=step if step != 0 else None,
        frames=int(values["stage_steps"]) * int(values["frames_per_step"]), fps=float(values["fps"]),
        encoding=values["encoding"], blur_px=float(values["blur_px"])))
    effects = build_effects(values["preset"], [e for e in values["effects"] if e])
    return Simulator(scene, effects, seed=int(values["seed"]) + seed_offset)


class SyntheticCamera(Node):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("synthetic_camera", **kwargs)
        declare_all(self, CAMERA_PARAMETERS)
        p = self.get_parameter
        self._values = values_of(self, CAMERA_PARAMETERS)
        self._sim = simulator_from_values(self._values)
        self._robot = self._robot_program(self._values)
        self._warn_fit(self._sim)
        self._chunk = 0
        self._frames = self._sim.run(CHUNK_FRAMES)       # the robot program's scene when there is one
        self.published = 0
        self._limit = int(p("frames").value)
        self._pool = None
        self._frame_id = str(p("frame_id").value)
        rel = ReliabilityPolicy.RELIABLE if p("reliability").value == "reliable" else ReliabilityPolicy.BEST_EFFORT
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(p("depth").value), reliability=rel)
        self.pub_image = self.create_publisher(Image, "camera/image_raw", qos)
        self.pub_info = self.create_publisher(CameraInfo, "camera/camera_info", qos)
        if self._robot is not None:
            from geometry_msgs.msg import PoseStamped
            self.pub_robot = self.create_publisher(PoseStamped, "robot/tool_pose", qos)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        fast = bool(p("max_rate").value)
        if fast and int(p("pool_frames").value) > 0:
            self._pool = [f.image for f in self._sim.run(int(p("pool_frames").value))]
        period = 1e-4 if fast else 1.0 / float(p("fps").value)
        self._timer = self.create_timer(period, self._tick)
        cam = self._sim.scene.camera
        self.get_logger().info(
            f"synthetic_camera: preset {self._values['preset']}, {cam.width}x{cam.height} at "
            f"{'max rate' if fast else str(p('fps').value) + ' fps'}, effects "
            f"{', '.join(e.name for e in self._sim.effects) or 'none'}")

    def _robot_program(self, values):
        """With ``robot_program``: the RobotMotion (None without), and the simulator's scene
        moved through it (station k's camera pose for ``robot_frames_per_station`` frames each)."""
        if not values["robot_program"]:
            return None
        from dataclasses import replace

        from vps_centroid.sim.robot import program_motion

        if int(values["pool_frames"]) > 0:
            raise ParameterError("robot_program and pool_frames cannot be combined (a pool repeats frames, the robot "
                                 "moves on)")
        offs = [math.radians(float(v)) for v in values["robot_joint_offset_deg"]]
        if len(offs) != 6 or not all(math.isfinite(v) for v in offs):
            raise ParameterError(f"robot_joint_offset_deg must be 6 finite angles, got {values['robot_joint_offset_deg']!r}")
        motion = program_motion(values["robot_program"], joint_offset_rad=offs, seed=int(values["seed"]))
        per = int(values["robot_frames_per_station"])
        poses = tuple(p for p in motion.camera_poses for _ in range(per))
        sim = self._sim
        self._sim = Simulator(replace(sim.scene, poses=poses), sim.effects, seed=sim.seed)
        self._robot_per = per
        return motion

    def _warn_fit(self, sim: Simulator) -> None:
        try:
            check_fits(sim)
        except VpsError as exc:           # a partial view is a legitimate scene: say so, go on
            self.get_logger().warning(str(exc))

    def _on_set_parameters(self, params) -> SetParametersResult:
        if not any(p.name in _SCENE_KEYS for p in params):
            return SetParametersResult(successful=True)
        if self._robot is not None:
            return SetParametersResult(successful=False, reason="the scene is the robot program's while it runs "
                                                                 "(robot_program is set)")
        try:
            values = values_of(self, CAMERA_PARAMETERS, params)
            sim = simulator_from_values(values)
        except (VpsError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._warn_fit(sim)
        self._values, self._sim, self._chunk = values, sim, 0
        self._frames = sim.run(CHUNK_FRAMES)
        self._pool = None
        return SetParametersResult(successful=True)

    @property
    def simulator(self) -> Simulator:
        return self._sim

    def _next_image(self) -> np.ndarray:
        if self._pool is not None:
            return self._pool[self.published % len(self._pool)]
        try:
            return next(self._frames).image
        except StopIteration:
            self._chunk += 1
            sim = simulator_from_values(self._values, seed_offset=self._chunk)
            if self._robot is not None:                 # the program is over: the robot stays at its last station
                from dataclasses import replace
                sim = Simulator(replace(sim.scene, poses=(self._robot.camera_poses[-1],)), sim.effects,
                                seed=sim.seed)
            self._frames = sim.run(CHUNK_FRAMES)
            return next(self._frames).image

    def _tick(self) -> None:
        if self._limit and self.published >= self._limit:
            self._timer.cancel()
            return
        stamp = self.get_clock().now().nanoseconds          # acquisition: before read-out
        image = self._next_image()
        self.pub_info.publish(convert.camera_info_msg(self._sim.scene.camera, stamp, self._frame_id))
        self.pub_image.publish(convert.image_msg_from_gray(image, stamp, self._frame_id))
        if self._robot is not None:
            k = min(self.published // self._robot_per, len(self._robot.commanded) - 1)
            self.pub_robot.publish(convert.pose_stamped_msg(self._robot.commanded[k], stamp, "base"))
        self.published += 1


def main(args=None) -> int:
    """``synthetic_camera`` executable."""
    return spin_node(SyntheticCamera, args, name="synthetic_camera", specs=CAMERA_PARAMETERS,
                     description=__doc__.split("\n\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
