"""Declared parameters of the nodes: one table per node, descriptors with ranges, and the
pure conversion from parameter values to the core's option objects.

A :class:`Spec` names a parameter, its default, a description (shown by ``ros2 param
describe``), an optional numeric range (checked by rclpy itself on declare and on every
set) and whether it is read-only after start-up (QoS and the like). The cross-field and
enumerated checks that rclpy cannot express are in the ``*_from_values`` functions, which
raise :class:`~vps_centroid.errors.ParameterError` with the offending value; the nodes call
them from ``add_on_set_parameters_callback`` and refuse the change with that message, so
the old value stays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vps_centroid.errors import ParameterError, TargetError
from vps_centroid.extract import ESTIMATORS, ExtractOptions
from vps_centroid.pose import PoseOptions
from vps_centroid.target import Target, load_target

__all__ = ["Spec", "declare_all", "values_of", "CENTROID_PARAMETERS", "CentroidConfig",
           "centroid_config_from_values", "RELIABILITIES", "help_text", "check_startup_args"]

RELIABILITIES = ("best_effort", "reliable")
POLARITIES = ("target", "bright", "dark", "auto")


@dataclass(frozen=True)
class Spec:
    """One declared parameter."""

    name: str
    default: object
    description: str
    range: tuple | None = None          # (from, to) inclusive, int or float like default
    read_only: bool = False
    choices: tuple | None = None        # for string parameters: documented and checked

    def descriptor(self):
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        text = self.description
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        d = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.range is not None:
            lo, hi = self.range
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        return d


def declare_all(node, specs) -> None:
    """Declare every parameter of ``specs`` on ``node`` (overrides and params files apply)."""
    for s in specs:
        node.declare_parameter(s.name, s.default, s.descriptor())


def values_of(node, specs, changes=()) -> dict:
    """Current values of ``specs`` with the not-yet-applied ``changes`` (rclpy Parameters)."""
    vals = {s.name: node.get_parameter(s.name).value for s in specs}
    for p in changes:
        if p.name in vals:
            vals[p.name] = p.value
    for s in specs:
        if s.choices and vals[s.name] not in s.choices:
            raise ParameterError(f"{s.name} must be one of {', '.join(s.choices)}, got {vals[s.name]!r}")
    return vals


# ---- centroid_node -------------------------------------------------------------------
CENTROID_PARAMETERS = (
    Spec("estimator", "weighted", "centroid estimator ('binary' is the paper's method)", choices=ESTIMATORS),
    Spec("threshold", -1.0, "gray level of the binarisation; < 0: automatic (midway between plate and circles)",
         range=(-1.0, 65535.0)),
    Spec("polarity", "target", "circle polarity; 'target' uses the target file's", choices=POLARITIES),
    Spec("min_area_px", 12.0, "smallest accepted blob area (px^2)", range=(0.0, 1.0e8)),
    Spec("max_area_px", 1.0e6, "largest accepted blob area (px^2)", range=(1.0, 1.0e8)),
    Spec("block_size", 25, "frames per averaged pose and averaged centroids (the paper's M, section 3.2.2)",
         range=(3, 100000)),
    Spec("target_file", "", "target YAML (rows, cols, pitch, radius, polarity); empty: the packaged 6 x 6"),
    Spec("compensate_tilt", True, "remove the perspective (tilt) and distortion bias of the centroids"),
    Spec("sigma_px", 0.0, "centroid noise std for the per-frame pose covariance (px); 0: from the residuals",
         range=(0.0, 100.0)),
    Spec("move_threshold_mm", 0.2, "a pose this far (mm) from the block's first restarts the block",
         range=(1e-6, 1e6)),
    # 0.25 deg: about 10 sigma of the out-of-plane rotation noise of single binary-centroid poses
    # (camera_sync, 6 x 6 target of 200 px: 0.023 deg); the pose tracker's 0.05 deg restarted
    # blocks on noise alone (76 restarts in 466 frames of the live demo)
    Spec("move_threshold_deg", 0.25, "a pose rotated this much (deg) from the block's first restarts the block",
         range=(1e-6, 180.0)),
    Spec("move_threshold_px", 0.5, "centroids moving this much (median, px) from the block's first restart "
         "the centroid block", range=(1e-6, 1e6)),
    Spec("image_reliability", "best_effort", "QoS reliability of the image and camera_info subscriptions",
         read_only=True, choices=RELIABILITIES),
    Spec("image_transport", "raw", "image input: 'raw' (sensor_msgs/Image on camera/image_raw) or 'compressed' "
         "(sensor_msgs/CompressedImage, jpeg or png, on camera/image_raw/compressed)", read_only=True,
         choices=("raw", "compressed")),
    Spec("image_depth", 1, "QoS depth (KEEP_LAST) of the image subscription", range=(1, 100), read_only=True),
    Spec("frame_queue", 1, "frames held for processing: 1 keeps only the latest (live: the freshest answer); a "
         "replay that must process every frame sets its burst; the oldest beyond it is dropped and counted",
         range=(1, 1000), read_only=True),
    Spec("inline_processing", True, "with frame_queue 1, the input thread processes each frame itself (no "
         "hand-off to a worker thread; a frame arriving meanwhile waits in the subscription); false: a worker "
         "thread processes, as with frame_queue > 1", read_only=True),
    Spec("diagnostics_period_s", 1.0, "period of /diagnostics (s)", range=(0.01, 60.0), read_only=True),
    Spec("opencv_threads", 1, "OpenCV's threads in the node's process (cv2.setNumThreads at start); 0: OpenCV's "
         "default, one per core. 1: tracked frames make few, short parallel calls, after each of which the pool's "
         "threads spin (about 1 ms of CPU per VGA frame, measured)", range=(0, 256), read_only=True),
    # bounds (issue 19): a frame outside them is refused with the reason and counted
    Spec("max_image_pixels", 5_242_880, "largest image accepted, width x height (px; default 5 Mpx, 2560 x 2048)",
         range=(1, 1_000_000_000)),
    Spec("frame_budget_s", 1.0, "time one frame may take; past it (checked between stages) the frame is abandoned "
         "and counted, and the next one is served (s)", range=(0.001, 600.0)),
    Spec("max_transitions", 50_000, "threshold crossings along the rows above which an image is refused as too "
         "busy before contours are traced (0: no bound)", range=(0, 1_000_000_000)),
    Spec("max_blobs", 5000, "contours above which an image is refused as too busy (0: no bound)",
         range=(0, 1_000_000_000)),
    Spec("full_search_every", 30, "frames in which every part of the image is searched once (one strip per "
         "frame) for circles coming into view; between full searches each circle is measured in a window around "
         "where the last frames put it, with the same result (1: search every frame in full)",
         range=(1, 100000)),
    Spec("target_tolerance_m", 0.0, "std of each circle centre's position on the real target (m), added to the "
         "pose covariances (manufacturing tolerance; averaging does not remove it)", range=(0.0, 0.01)),
)


@dataclass(frozen=True)
class CentroidConfig:
    """The processing options of ``centroid_node`` (one immutable snapshot per frame)."""

    extract: ExtractOptions
    pose: PoseOptions
    target: Target
    target_file: str
    block_size: int
    move_threshold_m: float
    move_threshold_rad: float
    move_threshold_px: float
    max_image_pixels: int = 5_242_880
    frame_budget_s: float = 1.0
    full_search_every: int = 30


def centroid_config_from_values(values: dict, *, previous: CentroidConfig | None = None) -> CentroidConfig:
    """Parameter values -> :class:`CentroidConfig`; raises ParameterError/TargetError with
    the reason (the node refuses the change)."""
    tfile = str(values["target_file"])
    if previous is not None and previous.target_file == tfile:
        target = previous.target
    else:
        try:
            target = load_target(tfile or None)
        except TargetError as exc:
            raise ParameterError(f"target_file: {exc}") from None
    thr = float(values["threshold"])
    if not math.isfinite(thr):
        raise ParameterError(f"threshold must be finite, got {thr!r}")
    pol = values["polarity"]
    if pol == "target":
        pol = target.polarity
    min_a, max_a = float(values["min_area_px"]), float(values["max_area_px"])
    if not min_a < max_a:
        raise ParameterError(f"min_area_px ({min_a!r}) must be smaller than max_area_px ({max_a!r})")
    extract = ExtractOptions(estimator=values["estimator"], threshold="auto" if thr < 0 else thr, polarity=pol,
                             min_area_px=min_a, max_area_px=max_a,
                             max_transitions=int(values.get("max_transitions", 50_000)),
                             max_blobs=int(values.get("max_blobs", 5000)))
    sigma = float(values["sigma_px"])
    comp = bool(values["compensate_tilt"])
    pose = PoseOptions(sigma_px=sigma if sigma > 0 else None, compensate_tilt=comp, compensate_distortion=comp,
                       target_tolerance_m=float(values.get("target_tolerance_m", 0.0)))
    block = int(values["block_size"])
    if block < 3:
        raise ParameterError(f"block_size must be >= 3, got {block!r}")
    return CentroidConfig(extract, pose, target, tfile, block, float(values["move_threshold_mm"]) * 1e-3,
                          math.radians(float(values["move_threshold_deg"])), float(values["move_threshold_px"]),
                          int(values.get("max_image_pixels", 5_242_880)), float(values.get("frame_budget_s", 1.0)),
                          int(values.get("full_search_every", 30)))


# ---- start-up: --help, params files --------------------------------------------------
def _type_name(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, (list, tuple)):
        return f"{_type_name(value[0]) if value else 'str'}[]"
    return "str[]" if "ARRAY" in str(value) else str(getattr(value, "name", value)).lower()


def help_text(name: str, specs, description: str = "") -> str:
    """``--help`` of a node executable: usage, description, every parameter with its type,
    default, range or choices, and whether it is read-only."""
    lines = [f"usage: ros2 run vps_centroid {name} [--help] [--ros-args [-p NAME:=VALUE] [--params-file FILE] "
             "[-r FROM:=TO]]", ""]
    if description:
        lines += [description.strip(), ""]
    lines.append("parameters (name, type, default):")
    for s in specs:
        default = s.default if isinstance(s.default, (bool, int, float, str, list, tuple)) else "(unset)"
        extra = []
        if s.choices:
            extra.append(f"one of {', '.join(s.choices)}")
        if s.range is not None:
            extra.append(f"range {s.range[0]} .. {s.range[1]}")
        if s.read_only:
            extra.append("read-only after start")
        lines.append(f"  {s.name} ({_type_name(s.default)}, default {default!r})")
        lines.append(f"      {s.description}" + (f" [{'; '.join(extra)}]" if extra else ""))
    return "\n".join(lines)


def _ros_arg_values(argv, flags) -> list:
    """The values following any of ``flags`` inside ``--ros-args ... [--]`` sections of ``argv``."""
    out, ros = [], False
    it = iter(argv)
    for a in it:
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a in flags:
            out.append(next(it, ""))
    return out


def _params_files(argv) -> list:
    return _ros_arg_values(argv, ("--params-file",))


def _overrides(argv) -> list:
    return [v.partition(":=")[0] for v in _ros_arg_values(argv, ("-p", "--param"))]


def _applies(key: str, name: str) -> bool:
    last = str(key).strip("/").split("/")[-1]
    return last in (name, "**", "*")


def _compatible(value, default) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, float)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, (list, tuple)):
        return isinstance(value, list) and all(_compatible(v, default[0]) for v in value) if default else True
    return True


def check_startup_args(argv, name: str, specs) -> list:
    """Read the ``--params-file`` files and ``-p`` names of ``argv`` as rclpy will.

    Returns the warnings (keys this node does not declare, quoted by name). Raises
    :class:`~vps_centroid.errors.ParameterError` for a file that cannot be read or is not
    a ROS parameters YAML, and for a value whose type is not the parameter's (rclpy
    refuses those with a traceback).
    """
    import yaml

    known = {s.name: s for s in specs}
    warnings = []
    for path in _params_files(argv):
        try:
            with open(path, encoding="utf-8") as f:
                data = yaml.safe_load(f)
        except OSError as err:
            raise ParameterError(f"params file {path!r}: {err.strerror}") from None
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" (line {mark.line + 1})" if mark is not None else ""
            raise ParameterError(f"params file {path}: not valid YAML{where}: "
                                 f"{getattr(err, 'problem', None) or err}") from None
        if not isinstance(data, dict):
            raise ParameterError(f"params file {path}: expected 'NODE: {{ros__parameters: {{...}}}}', "
                                 f"got {type(data).__name__}")
        for key, section in data.items():
            if not _applies(key, name):
                continue
            if not isinstance(section, dict) or "ros__parameters" not in section:
                raise ParameterError(f"params file {path}: {key!r} has no 'ros__parameters:' mapping")
            params = section["ros__parameters"] or {}
            if not isinstance(params, dict):
                raise ParameterError(f"params file {path}: {key}/ros__parameters is not a mapping")
            for pname, value in _flatten(params):
                spec = known.get(pname)
                if spec is None:
                    close = _closest(pname, known)
                    warnings.append(f"params file {path}: unknown parameter {pname!r} for {name} (ignored)"
                                    + (f"; did you mean {close!r}?" if close else ""))
                elif not _compatible(value, spec.default):
                    hint = " (write it with a decimal point)" if isinstance(spec.default, float) and isinstance(
                        value, int) and not isinstance(value, bool) else ""
                    raise ParameterError(f"params file {path}: {pname} must be {_type_name(spec.default)}, "
                                         f"got {value!r}{hint}")
    for pname in _overrides(argv):
        if pname and pname not in known:
            close = _closest(pname, known)
            warnings.append(f"-p {pname}: unknown parameter for {name} (ignored)"
                            + (f"; did you mean {close!r}?" if close else ""))
    return warnings


def _flatten(params: dict, prefix: str = ""):
    for k, v in params.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _closest(name: str, known) -> str:
    import difflib

    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.75)
    return match[0] if match else ""
