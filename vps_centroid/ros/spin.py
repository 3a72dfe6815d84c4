"""How every node executable runs: help, start-up checks, init, build, spin, shut down.

- ``--help`` / ``-h`` prints the executable's parameters with their defaults and exits 0
  without starting rclpy.
- ``--params-file`` files are read before rclpy is: a file that is missing or not a ROS
  parameters YAML is one line ``ERROR: ...`` and exit 2 (rclpy would end in a traceback);
  keys under this node that it does not declare (``estimater: binary``) are warned about by
  name, as are ``-p`` overrides of undeclared names.
- A bad start-up value or a parameter of the wrong type is one line ``ERROR: ...`` and
  exit 2.
- Parameter changes at run time are logged (name, old -> new).
- SIGINT, an external shutdown, or an RCLError / RuntimeError raised because SIGINT shut
  the context down mid-spin (wait set, take or publish) is a clean exit 0. Only those are caught
  (ros2/demos' habit). A node with a ``done`` future ends when it completes.
"""
from __future__ import annotations

import sys

from vps_centroid.blas import pin_one_blas_thread
from vps_centroid.errors import VpsError

from .params import check_startup_args, help_text

__all__ = ["spin_node", "startup", "log_parameter_changes"]


def startup(argv, name: str, specs, description: str = ""):
    """The checks before rclpy starts: ``(exit_code, warnings)``; exit_code is None when the
    executable should go on (0 after ``--help``, 2 after a bad params file)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    if any(a in ("-h", "--help") for a in argv[:ros_at]):
        print(help_text(name, specs, description))
        return 0, []
    try:
        warnings = check_startup_args(argv, name, specs)
    except VpsError as err:
        print(f"ERROR: {err}", flush=True)
        return 2, []
    return None, warnings


def log_parameter_changes(node, specs) -> None:
    """Log every successful change of a parameter of ``specs`` at run time (old -> new)."""
    from rclpy.exceptions import ParameterUninitializedException

    names = {s.name for s in specs}
    last = {}
    for n in names:
        try:
            last[n] = node.get_parameter(n).value
        except ParameterUninitializedException:       # declared by type, no value yet
            last[n] = None

    def on_set(params) -> None:
        for p in params:
            if p.name in names:
                old = last.get(p.name)
                if old != p.value:
                    node.get_logger().info(f"parameter {p.name}: {old!r} -> {p.value!r}")
                last[p.name] = p.value

    node.add_post_set_parameters_callback(on_set)


def spin_node(make_node, args=None, *, name: str = "", specs=(), description: str = "") -> int:
    """Run ``make_node()`` until shutdown (or its ``done`` future); the executable's exit code."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    code, warnings = startup(args, name, specs, description)
    if code is not None:
        return code
    pin_one_blas_thread()                           # no spinning BLAS threads (vps_centroid.blas)
    try:
        rclpy.init(args=args)
    except _rclpy.RCLError as err:                 # e.g. a params file rcl cannot parse
        print(f"ERROR: cannot start: {str(err).splitlines()[0]}", flush=True)
        return 2
    node = None
    try:
        try:
            node = make_node()
        except (VpsError, ParameterException) as err:   # a bad value at start: one line
            print(f"ERROR: {err}".splitlines()[0], flush=True)
            return 2
        for w in warnings:
            node.get_logger().warning(w)
        if specs:
            log_parameter_changes(node, specs)
        done = getattr(node, "done", None)
        if done is not None:
            rclpy.spin_until_future_complete(node, done)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (_rclpy.RCLError, RuntimeError):
        # SIGINT shut the context down while the executor was taking a message (rclpy raises
        # RCLError, or pybind11's RuntimeError "Unable to convert call argument"): a clean stop
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
