"""The whole chain on a simulated robot: a UR5 (nominal DH) whose joint 2 is off by 0.05 deg
carries the camera; a calibration program (hand-eye) and a verification program (accuracy,
returns, small steps) are rendered and written as recordings with the robot's reported pose
topic; then ``vps_analysis handeye`` and ``vps_analysis verify --arm ur5`` on them.

Run: nice -n 10 .venv/bin/python bench/bench_verify.py --out DIR [--frames 16] [--offset-deg 0.05]
Prints both commands' summaries; DIR holds the recordings, JSON and verify.html.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from vps_analysis.cli import main as cli
from vps_analysis.robot_recording import write_robot_recording
from vps_centroid.camera import CameraModel
from vps_centroid.sim.effects import GrayNoise
from vps_centroid.sim.robot import program_motion
from vps_centroid.target import load_target

CAMERA = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)


def make(out: Path, *, offset_deg=0.05, joint=2, frames=16, seed=0, supersample=8, repeat_um=2.0):
    """Render the calibration and verification programs of the default cell
    (:func:`vps_centroid.sim.robot.program_motion`) as two recordings in ``out``."""
    target = load_target()
    offs = [0.0] * 6
    offs[joint] = math.radians(offset_deg)
    cal = program_motion("calibration", joint_offset_rad=offs, repeat_sigma_m=repeat_um * 1e-6, seed=seed)
    fx = [GrayNoise(sigma_gray=1.0)]
    write_robot_recording(out / "calibration.mcap", cal, CAMERA, target, frames_per_station=3, effects=fx,
                          seed=seed, supersample=supersample)
    mot = program_motion("verification", joint_offset_rad=offs, repeat_sigma_m=repeat_um * 1e-6, seed=seed)
    write_robot_recording(out / "verification.mcap", mot, CAMERA, target, frames_per_station=frames, effects=fx,
                          seed=seed + 1, supersample=supersample, progress=True)
    return mot


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--frames", type=int, default=16, help="images per verification station")
    ap.add_argument("--offset-deg", type=float, default=0.05)
    ap.add_argument("--supersample", type=int, default=8)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    make(a.out, offset_deg=a.offset_deg, frames=a.frames, supersample=a.supersample)
    print(f"rendered in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    rc = cli(["handeye", str(a.out / "calibration.mcap"), "--json", str(a.out / "handeye.json")])
    if rc:
        return rc
    return cli(["verify", str(a.out / "verification.mcap"), "--handeye", str(a.out / "handeye.json"), "--arm", "ur5",
                "--json", str(a.out / "verify.json"), "--html", str(a.out / "html")])


if __name__ == "__main__":
    sys.exit(main())
