"""launch/vps.launch.py names only executables and parameters that exist and is installed to
share/: checked from the sources (no rclpy, no launch), so this runs everywhere. Running it is
test/ros/test_launch.py (where ``launch`` imports)."""
import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "vps.launch.py"
SHELLS = ROOT / "vps_centroid" / "ros"
#: the parameter tables each executable declares (its module's main passes them to --help)
TABLES = {"centroid_node": ("CENTROID_PARAMETERS", "OUTPUT_PARAMETERS"), "synthetic_camera": ("CAMERA_PARAMETERS",),
          "recorder": ("recorder_parameters",), "player": ("PLAYER_PARAMETERS",)}


def _console_scripts() -> dict:
    tree = ast.parse((ROOT / "setup.py").read_text())
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and re.fullmatch(
                r"\w+ = [\w.]+:\w+", node.value):
            name, target = node.value.split(" = ")
            out[name] = target.split(":")[0]
    return out


def _spec_names(table: str) -> set:
    """Names of the Spec(...) entries of the tuple assignment or function ``table`` in ros/."""
    for path in SHELLS.glob("*.py"):
        for node in ast.parse(path.read_text()).body:
            hit = (isinstance(node, ast.Assign) and any(getattr(t, "id", "") == table for t in node.targets)) or (
                isinstance(node, ast.FunctionDef) and node.name == table)
            if hit:
                return {c.args[0].value for c in ast.walk(node) if isinstance(c, ast.Call)
                        and getattr(c.func, "id", "") == "Spec" and c.args and isinstance(c.args[0], ast.Constant)}
    raise AssertionError(f"no parameter table {table} in {SHELLS}")


def _launch_nodes() -> list:
    tree = ast.parse(LAUNCH.read_text())
    nodes = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            params = set()
            for item in getattr(kw.get("parameters"), "elts", []):
                if isinstance(item, ast.Dict):
                    params |= {k.value for k in item.keys if isinstance(k, ast.Constant)}
            nodes.append((ast.literal_eval(kw["package"]), ast.literal_eval(kw["executable"]), params))
    return nodes


def test_launch_file_names_only_executables_and_parameters_that_exist():
    scripts = _console_scripts()
    nodes = _launch_nodes()
    assert [exe for _, exe, _ in nodes] == ["synthetic_camera", "centroid_node", "recorder"]
    for package, exe, params in nodes:
        assert package == "vps_centroid" and exe in scripts, exe
        module = ROOT / (scripts[exe].replace(".", "/") + ".py")
        source = module.read_text()
        assert all(t in source for t in TABLES[exe]), (exe, TABLES[exe])     # the tables it declares
        declared = set().union(*(_spec_names(t) for t in TABLES[exe]))
        assert params and params <= declared, (exe, params - declared)


def test_the_tables_are_what_the_nodes_declare():
    assert "estimator" in _spec_names("CENTROID_PARAMETERS") and "camera_frame" in _spec_names("OUTPUT_PARAMETERS")
    assert "preset" in _spec_names("CAMERA_PARAMETERS") and "output" in _spec_names("recorder_parameters")
    with pytest.raises(AssertionError, match="no parameter table"):
        _spec_names("NO_SUCH_PARAMETERS")


def test_launch_file_is_installed_to_share():
    tree = ast.parse((ROOT / "setup.py").read_text())
    text = ast.unparse(tree)
    assert "share/{PACKAGE}/launch" in text and "launch/*.launch.py" in text


def test_the_shipped_params_file_names_every_parameter_of_centroid_node():
    import yaml

    data = yaml.safe_load((ROOT / "config" / "centroid_node.yaml").read_text())
    keys = set(data["/**"]["ros__parameters"])
    assert keys == _spec_names("CENTROID_PARAMETERS") | _spec_names("OUTPUT_PARAMETERS")
