"""``vps_analysis handeye`` and ``vps_analysis verify`` end to end: the robot_cal_tools folder,
a rendered robot recording with a PoseStamped robot topic, and bad input."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from vps_analysis.cli import main
from vps_analysis.robot_recording import write_robot_recording
from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.handeye import pose_error
from vps_centroid.sim.effects import GrayNoise
from vps_centroid.sim.robot import RobotErrors, robot_motion_to, ur5, verification_program
from vps_centroid.target import load_target

REPO = Path(__file__).resolve().parents[2]
SET = REPO / "data" / "robot_cal_tools" / "test_set_10x10"
CAM = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)
X = Pose(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.0, 0.05, 0.03])
Y = Pose(np.diag([1.0, -1.0, -1.0]), [-0.55, -0.11, -0.05])
Q0 = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])


def test_handeye_on_the_robot_cal_tools_folder(tmp_path, capsys):
    out = tmp_path / "he.json"
    assert main(["handeye", str(SET), "--detector", "opencv", "--json", str(out), "--plot",
                 str(tmp_path / "he.png")]) == 0
    d = json.loads(out.read_text())
    assert d["images_used"] == 15 and d["ratio_to_best_closed_form"] <= 0.8
    assert len(d["closed_forms"]) == 5 and (tmp_path / "he.png").stat().st_size > 1000
    assert "15 of 15 images used" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["handeye", "/nonexistent/folder"], "no such file"),
    (["handeye", str(SET), "--threshold", "dark"], "--threshold"),
    (["verify", str(SET / "cal_data.yaml"), "--handeye", "/nonexistent.json"], "cannot read"),
])
def test_bad_input_is_one_line_and_exit_2(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ERROR:") and msg in err[0]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robot")
    arm = ur5()
    wp, labels = verification_program(arm, X, Y, n_positions=6, returns=2, steps_m=(0.001,), rng=5)
    err = RobotErrors(joint_offset_rad={2: math.radians(0.05)})
    mot = robot_motion_to(arm, err, X, Y, wp, q0=Q0, labels=labels)
    path = tmp / "robot.mcap"
    write_robot_recording(path, mot, CAM, load_target(), frames_per_station=5, effects=[GrayNoise(sigma_gray=1.0)],
                          supersample=4)
    return path, mot


@pytest.mark.slow
def test_handeye_and_verify_on_a_robot_recording(recording, tmp_path):
    path, mot = recording
    he = tmp_path / "he.json"
    assert main(["handeye", str(path), "--every", "5", "--json", str(he)]) == 0      # one image a station
    d = json.loads(he.read_text())
    # the robot's pose is written a third of a frame either side of each image; moves fall between
    assert d["images_used"] == len(mot.commanded)
    # the joint offset shifts X and Y, so only a loose check against the truth here
    x = Pose.from_quaternion(d["wrist_T_camera"]["quaternion_xyzw"], d["wrist_T_camera"]["position_m"])
    assert np.linalg.norm(pose_error(X, x)[0]) < 0.01
    out = tmp_path / "v.json"
    assert main(["verify", str(path), "--handeye", str(he), "--arm", "ur5", "--json", str(out),
                 "--html", str(tmp_path / "html")]) == 0
    v = json.loads(out.read_text())
    assert v["stations"] == len(mot.commanded)
    assert {r["label"] for r in v["repeatability"]} == {"S0", "S1"}
    assert len(v["incremental"]) == 1
    assert abs(v["incremental"][0]["commanded_step_mm"][0] - 1.0) < 1e-6
    assert {x["requirement"] for x in v["verdicts"]} == {"accuracy", "incremental", "repeatability"}
    page = (tmp_path / "html" / "verify.html").read_text()
    assert "Can this camera verify the FTS requirements?" in page and "data:image/png;base64" in page


def test_the_written_out_choices_are_the_cores():
    from vps_analysis.commands import handeye, verify
    from vps_centroid.extract import ESTIMATORS
    from vps_centroid.handeye import CLOSED_FORMS, MOUNTS

    assert handeye.ESTIMATOR_CHOICES == ESTIMATORS == verify.ESTIMATOR_CHOICES
    assert handeye.MOUNT_CHOICES == MOUNTS and handeye.CLOSED_FORM_CHOICES == tuple(CLOSED_FORMS)


def test_importing_the_commands_imports_nothing_heavy_beyond_the_cli():
    """The command modules import OpenCV, SciPy, matplotlib and mcap inside their functions
    (the CLI lists and helps without them); compared with what importing the CLI itself
    brings in, so the check holds whether the package root is lazy or not."""
    import subprocess
    import sys

    def heavy_after(code):
        out = subprocess.run([sys.executable, "-c", code + "; import sys; print(' '.join(sorted(sys.modules)))"],
                             capture_output=True, text=True, check=True).stdout.split()
        return {m.split(".")[0] for m in out} & {"cv2", "scipy", "matplotlib", "mcap"}

    base = heavy_after("import vps_analysis.cli")
    assert heavy_after("import vps_analysis.cli, vps_analysis.commands.handeye, vps_analysis.commands.verify") == base


def test_robot_poses_read_from_tf_equal_the_posestamped_ones(tmp_path):
    from vps_analysis.bag import open_bag
    from vps_analysis.robot_recording import read_robot_poses

    arm = ur5()
    wp, labels = verification_program(arm, X, Y, n_positions=2, returns=1, steps_m=(), rng=1)
    mot = robot_motion_to(arm, RobotErrors(), X, Y, wp, q0=Q0, labels=labels)
    path = tmp_path / "tf.mcap"
    write_robot_recording(path, mot, CAM, load_target(), frames_per_station=2, supersample=2, tf=True)
    bag = open_bag(path)
    st_ps, ps = read_robot_poses(bag, "/robot/tool_pose")
    st_tf, tf = read_robot_poses(bag, "/tf", tf_frames=("base", "tool0"))
    assert np.array_equal(st_ps, st_tf) and len(tf) == len(ps) == 2 * 2 * len(mot.commanded)
    for a, b in zip(ps, tf):
        dp, dr = pose_error(a, b)
        assert np.linalg.norm(dp) < 1e-12 and np.linalg.norm(dr) < 1e-12
    with pytest.raises(Exception, match="tf-frames"):
        read_robot_poses(bag, "/tf")
    with pytest.raises(Exception, match="no TF chain"):
        read_robot_poses(bag, "/tf", tf_frames=("base", "camera"))
