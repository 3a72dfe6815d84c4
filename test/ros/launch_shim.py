"""What ``ros2 launch`` does with launch/vps.launch.py, for a machine without ``launch``.

The pip-installed ROS 2 has no ``launch``/``launch_ros`` wheels, so test/ros/test_launch.py
skips here. This module stands in for the few pieces of their API the launch file uses
(``LaunchDescription``, ``DeclareLaunchArgument``, ``IfCondition``, ``LaunchConfiguration``,
``launch_ros.actions.Node``), with their documented semantics:

- a launch argument's value is the one given, else its ``default_value``; an argument that is
  given but not declared, or declared without a default and not given, is an error;
- ``IfCondition`` accepts ``true``/``false``/``1``/``0`` (any case) and refuses anything else;
- ``Node`` runs ``lib/<package>/<executable>`` found through the ament index (as ``ros2 run``),
  with ``--ros-args -r __node:=<name>``, each parameters-file entry as ``--params-file``, each
  dict written to a YAML parameters file of its own (values typed by YAML, as
  ``launch_ros.utilities.evaluate_parameters`` does, strings kept where YAML gives no scalar),
  and each remapping as ``-r from:=to``.

It is written by hand because no installable library provides it; it covers only what the
launch file uses, and refuses anything else (an unknown keyword is a TypeError), so a launch
file that grows a feature this does not know fails here instead of passing untested.
"""
from __future__ import annotations

import importlib.util
import os
import sys
import types
from pathlib import Path

import yaml

TRUE, FALSE = ("true", "1"), ("false", "0")


class LaunchConfiguration:
    def __init__(self, variable_name: str):
        self.name = variable_name


class DeclareLaunchArgument:
    def __init__(self, name: str, *, default_value=None, description: str = ""):
        self.name, self.default, self.description = name, default_value, description


class IfCondition:
    def __init__(self, predicate):
        self.predicate = predicate


class LaunchDescription:
    def __init__(self, entities):
        self.entities = list(entities)


class Node:
    def __init__(self, *, package: str, executable: str, name: str | None = None, output: str = "log",
                 condition=None, parameters=(), remappings=()):
        self.package, self.executable, self.name, self.output = package, executable, name, output
        self.condition, self.parameters, self.remappings = condition, list(parameters), list(remappings)


def _resolve(value, args: dict) -> str:
    if isinstance(value, LaunchConfiguration):
        if value.name not in args:
            raise KeyError(f"launch configuration {value.name!r} is not declared")
        return args[value.name]
    if isinstance(value, str):
        return value
    raise TypeError(f"substitution {type(value).__name__} is not known to the launch shim")


def _truth(text: str) -> bool:
    if text.lower() in TRUE:
        return True
    if text.lower() in FALSE:
        return False
    raise ValueError(f"IfCondition: {text!r} is not a valid boolean (true, false, 1, 0)")


def _typed(text: str):
    value = yaml.safe_load(text) if text != "" else ""
    return value if isinstance(value, (bool, int, float, str)) else text


def modules() -> dict:
    """Stand-ins for the modules the launch file imports, for ``sys.modules``."""
    mods = {n: types.ModuleType(n) for n in ("launch", "launch.actions", "launch.conditions",
                                             "launch.substitutions", "launch_ros", "launch_ros.actions")}
    mods["launch"].LaunchDescription = LaunchDescription
    mods["launch.actions"].DeclareLaunchArgument = DeclareLaunchArgument
    mods["launch.conditions"].IfCondition = IfCondition
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    mods["launch_ros.actions"].Node = Node
    return mods


def plan(launch_file: Path, arguments: dict, workdir: Path) -> list[tuple[str, list[str]]]:
    """``(node name, command line)`` of each process ``ros2 launch launch_file k:=v ...`` starts.

    Must run with the stand-in modules in ``sys.modules`` (see :func:`modules`) and the package's
    install prefix on ``AMENT_PREFIX_PATH``; parameter files are written to ``workdir``.
    """
    from ament_index_python.packages import get_package_prefix

    spec = importlib.util.spec_from_file_location("launched_file", launch_file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    declared = {e.name: e for e in ld.entities if isinstance(e, DeclareLaunchArgument)}
    unknown = set(arguments) - set(declared)
    if unknown:
        raise KeyError(f"arguments not declared by the launch file: {sorted(unknown)}")
    values = {}
    for name, arg in declared.items():
        if name in arguments:
            values[name] = str(arguments[name])
        elif arg.default is None:
            raise KeyError(f"launch argument {name!r} has no default and was not given")
        else:
            values[name] = _resolve(arg.default, values)
    out = []
    for n, node in enumerate(e for e in ld.entities if isinstance(e, Node)):
        if node.condition is not None and not _truth(_resolve(node.condition.predicate, values)):
            continue
        exe = Path(get_package_prefix(node.package)) / "lib" / node.package / node.executable
        if not os.access(exe, os.X_OK):
            raise FileNotFoundError(f"executable {node.executable!r} not found in {exe.parent}")
        cmd = [str(exe), "--ros-args"]
        if node.name:
            cmd += ["-r", f"__node:={node.name}"]
        for k, entry in enumerate(node.parameters):
            if isinstance(entry, dict):
                params = {str(_resolve(key, values)): _typed(_resolve(v, values)) for key, v in entry.items()}
                path = workdir / f"{node.name or n}_{k}.yaml"
                path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
                cmd += ["--params-file", str(path)]
            else:
                cmd += ["--params-file", _resolve(entry, values)]
        for src, dst in node.remappings:
            cmd += ["-r", f"{_resolve(src, values)}:={_resolve(dst, values)}"]
        out.append((node.name or node.executable, cmd))
    return out


def plan_with_shim(launch_file: Path, arguments: dict, workdir: Path) -> list[tuple[str, list[str]]]:
    """:func:`plan` with the stand-in modules installed for the call only."""
    saved = {k: sys.modules.get(k) for k in modules()}
    sys.modules.update(modules())
    try:
        return plan(launch_file, arguments, workdir)
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
