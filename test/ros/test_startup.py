"""Start-up of every executable: --help lists the parameters with their defaults and exits
without starting rclpy; a params file with a typo is warned about by name; a broken params
file or a value of the wrong type is one line ``ERROR: ...`` and exit 2; run-time changes
are logged."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402

from vps_centroid.errors import ParameterError  # noqa: E402
from vps_centroid.ros.params import CENTROID_PARAMETERS, check_startup_args, help_text  # noqa: E402
from vps_centroid.ros.spin import log_parameter_changes, startup  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
EXECUTABLES = ("centroid_node", "synthetic_camera", "recorder", "player")


def _run(name, *args, timeout=120):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", f"vps_centroid.ros.{name}", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


def _params(tmp_path, text, name="p.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("name", EXECUTABLES)
def test_help_prints_every_parameter_with_its_default_and_exits(name):
    proc = _run(name, "--help")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out = proc.stdout
    assert out.startswith(f"usage: ros2 run vps_centroid {name}")
    assert "[INFO]" not in out and "[WARN]" not in out           # no node was made
    lines = [ln.strip() for ln in out.splitlines()]
    if name == "centroid_node":
        assert "estimator (str, default 'weighted')" in lines and "block_size (int, default 25)" in lines
        assert "overlay_rate_hz (float, default 5.0)" in lines
        assert sum(ln.startswith(s.name + " (") for s in CENTROID_PARAMETERS for ln in lines) == len(CENTROID_PARAMETERS)
    if name == "player":
        assert "rate (float, default 1.0)" in lines and "loop (bool, default False)" in lines


def test_help_does_not_start_rclpy():
    assert startup(["--help"], "centroid_node", CENTROID_PARAMETERS) == (0, [])
    assert not rclpy.ok()                     # the default context was never initialised


def test_a_typo_in_a_params_file_is_warned_about_by_name(tmp_path):
    f = _params(tmp_path, "/**:\n  ros__parameters:\n    estimater: binary\n    block_size: 10\n"
                          "other_node:\n  ros__parameters:\n    anything: 1\n")
    warnings = check_startup_args(["--ros-args", "--params-file", f, "-p", "blok_size:=3"], "centroid_node",
                                  CENTROID_PARAMETERS)
    assert len(warnings) == 2
    assert "unknown parameter 'estimater' for centroid_node" in warnings[0] and "'estimator'" in warnings[0]
    assert "-p blok_size" in warnings[1] and "'block_size'" in warnings[1]


def test_the_running_node_warns_about_the_typo(tmp_path):
    f = _params(tmp_path, "centroid_node:\n  ros__parameters:\n    estimater: binary\n")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "vps_centroid.ros.centroid_node", "--ros-args", "--params-file", f],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env)
    out = []
    try:
        end = time.monotonic() + 90
        while time.monotonic() < end:
            line = proc.stdout.readline()
            if not line:
                break
            out.append(line)
            if "estimater" in line:
                break
    finally:
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=30)[0]
    text = "".join(out) + rest
    assert "[WARN]" in text and "unknown parameter 'estimater'" in text and "did you mean 'estimator'" in text, text
    assert proc.returncode == 0


@pytest.mark.parametrize("content, want", [
    ("/**:\n  ros__parameters:\n    block_size: [1, 2\n", "not valid YAML (line"),
    ("/**:\n  ros__parameters:\n    block_size: ten\n", "block_size must be int, got 'ten'"),
    ("/**:\n  ros__parameters:\n    min_area_px: 12\n", "min_area_px must be float, got 12 (write it with a decimal point)"),
    ("- a list\n", "expected 'NODE: {ros__parameters: {...}}'"),
    ("centroid_node:\n  parameters:\n    block_size: 3\n", "has no 'ros__parameters:' mapping"),
])
def test_a_bad_params_file_is_one_line_and_exit_2(tmp_path, content, want):
    proc = _run("centroid_node", "--ros-args", "--params-file", _params(tmp_path, content))
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("ERROR: ") and want in lines[0], lines


@pytest.mark.parametrize("name, args, want", [
    ("centroid_node", ["--ros-args", "-p", "block_size:=abc"], "block_size"),
    ("centroid_node", ["--ros-args", "-p", "block_size:=1"], "block_size"),
    ("centroid_node", ["--ros-args", "--params-file", "/nonexistent/p.yaml"], "No such file"),
    ("synthetic_camera", ["--ros-args", "-p", "fps:=15"], "fps"),
    ("recorder", ["--ros-args", "-p", "output:=x.txt"], "must end in .mcap"),
])
def test_a_wrong_type_or_value_is_one_line_and_exit_2(name, args, want):
    proc = _run(name, *args)
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("ERROR: ") and want in lines[0], lines


def test_params_file_errors_quote_the_file(tmp_path):
    with pytest.raises(ParameterError, match=r"params file '/nonexistent/x.yaml': No such file"):
        check_startup_args(["--ros-args", "--params-file", "/nonexistent/x.yaml"], "n", CENTROID_PARAMETERS)
    assert "usage: ros2 run vps_centroid n" in help_text("n", CENTROID_PARAMETERS)


def test_run_time_changes_are_logged(context, capfd):
    from vps_centroid.ros.centroid_node import CentroidNode

    node = CentroidNode(context=context)
    try:
        log_parameter_changes(node, CENTROID_PARAMETERS)
        assert node.set_parameters([Parameter("estimator", value="binary")])[0].successful
        assert not node.set_parameters([Parameter("estimator", value="bogus")])[0].successful
        node.set_parameters([Parameter("block_size", value=40)])
    finally:
        node.destroy_node()
    err = capfd.readouterr().err
    assert "parameter estimator: 'weighted' -> 'binary'" in err and "parameter block_size: 25 -> 40" in err
    assert "bogus" not in err                        # a refused change is not logged as made
