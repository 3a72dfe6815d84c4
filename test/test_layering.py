"""The layering is a test (DESIGN.md, Layers; issue 15):

- the core (``vps_centroid`` outside ``ros/``) and the offline tool never import rclpy or a
  message package;
- the core never imports the offline tool;
- the ROS shells (``vps_centroid/ros/``) import only rclpy, the message packages and
  ``vps_centroid`` of the project (plus the standard library and the core's own third-party
  libraries): they never import ``vps_analysis``, so a robot can run the nodes from the core
  alone.
"""
import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "vps_centroid"
SHELLS = CORE / "ros"
#: third-party libraries the package depends on (setup.py install_requires)
THIRD_PARTY = {"numpy", "cv2", "scipy", "yaml", "mcap", "mcap_ros2", "rosbags", "matplotlib", "statsmodels",
               "allantools", "tqdm", "numba", "threadpoolctl"}
#: ROS packages a shell may import besides the message packages (*_msgs, *_interfaces)
ROS = {"rclpy", "tf2_ros", "launch", "launch_ros"}


def _imports(path: Path):
    """Top-level module names imported by ``path`` (absolute imports only), with line numbers."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0], node.lineno


def _is_ros(name: str) -> bool:
    return name in ROS or name.endswith("_msgs") or name.endswith("_interfaces") or name.startswith("rosidl")


def test_importing_core_and_analysis_leaves_rclpy_out():
    code = ("import sys, vps_centroid, vps_centroid.sim, vps_analysis, vps_analysis.cli;"
            "vps_analysis.cli.build_parser();"
            "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.') "
            "or m.split('.')[0].endswith('_msgs'));"
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_core_imports_neither_ros_nor_the_offline_tool():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {name}"
           for p in sorted(CORE.rglob("*.py")) if SHELLS not in p.parents
           for name, line in _imports(p) if name == "vps_analysis" or _is_ros(name)]
    assert bad == []


def test_the_ros_shells_import_only_rclpy_message_packages_and_the_core():
    allowed = set(sys.stdlib_module_names) | THIRD_PARTY | {"vps_centroid"}
    files = sorted(SHELLS.glob("*.py"))
    assert len(files) >= 7
    bad = [f"{p.relative_to(ROOT)}:{line} imports {name}"
           for p in files for name, line in _imports(p) if not (name in allowed or _is_ros(name))]
    assert bad == []


def test_importing_every_node_leaves_the_offline_tool_out():
    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("rclpy is not installed (the ROS 2 wheels: pip install -e '.[ros]')")
    mods = [f"vps_centroid.ros.{p.stem}" for p in sorted(SHELLS.glob("*.py")) if p.stem != "__init__"]
    code = (f"import sys, importlib; [importlib.import_module(m) for m in {mods!r}];"
            "print(','.join(sorted(m for m in sys.modules if m.split('.')[0] == 'vps_analysis')))")
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == ""


def test_the_nodes_pure_helpers_live_in_the_core():
    from vps_centroid import streams

    assert streams.StampGapCounter.__module__ == "vps_centroid.streams"
    assert streams.CentroidAverager.__module__ == "vps_centroid.streams"
    # no class of the node's file is a pure helper any more: each one is the node or private
    tree = ast.parse((SHELLS / "centroid_node.py").read_text())
    classes = [n for n in tree.body if isinstance(n, ast.ClassDef)]
    assert all(c.name.startswith("_") or any(getattr(b, "id", "") == "Node" for b in c.bases) for c in classes), \
        [c.name for c in classes]


def test_synthetic_camera_builds_its_scene_through_the_simulator_package():
    names = {name for name, _ in _imports(SHELLS / "synthetic_camera.py")}
    assert "vps_analysis" not in names
    text = (SHELLS / "synthetic_camera.py").read_text()
    assert "vps_centroid.sim.build" in text


def test_old_imports_of_the_message_layouts_keep_working():
    from vps_analysis.bag import messages, writer
    from vps_centroid import bagio, interfaces

    for name in ("PointFieldSpec", "CENTROID_FIELDS", "AVERAGED_FIELDS", "CentroidCloud", "pack_centroids",
                 "unpack_centroids", "DiagnosticStatusSpec", "POINTFIELD_DTYPES"):
        assert getattr(messages, name) is getattr(interfaces, name), name
    assert messages.typestore is bagio.typestore
    assert writer.BagWriter is bagio.BagWriter
