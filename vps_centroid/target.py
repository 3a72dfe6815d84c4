"""The planar target: a rows x cols grid of circles.

Target frame (DESIGN.md): origin at the centre of the grid, x along increasing column,
y along increasing row, z = x cross y. Feature ids are row-major from row 0, column 0.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import TargetError

__all__ = ["Target", "load_target", "default_target_path", "POLARITIES", "plausibility_warnings",
           "ImplausibleTargetWarning"]

POLARITIES = ("bright", "dark")


@dataclass(frozen=True)
class Target:
    """A rows x cols grid of circles of one radius.

    Parameters
    ----------
    rows, cols : int
        Grid size, both >= 1 and rows * cols >= 4.
    pitch_m : float
        Centre-to-centre distance (m), > 2 * radius_m.
    radius_m : float
        Circle radius (m), > 0.
    polarity : {"bright", "dark"}
        ``bright``: light circles on a dark plate (the paper's target).
    """

    rows: int
    cols: int
    pitch_m: float
    radius_m: float
    polarity: str = "bright"

    def __post_init__(self):
        for name in ("rows", "cols"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise TargetError(f"target {name} must be a whole number >= 1, got {value!r}")
        if self.rows * self.cols < 4:
            raise TargetError(f"target needs at least 4 circles, got {self.rows} x {self.cols}")
        for name in ("pitch_m", "radius_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) or value <= 0:
                raise TargetError(f"target {name.removesuffix('_m')} must be a length > 0 m, got {value!r}")
        if self.pitch_m <= 2 * self.radius_m:
            raise TargetError(
                f"target circles overlap: pitch {self.pitch_m} m <= diameter {2 * self.radius_m} m"
            )
        if self.polarity not in POLARITIES:
            raise TargetError(f"target polarity must be one of {POLARITIES}, got {self.polarity!r}")

    @property
    def count(self) -> int:
        """Number of circles."""
        return self.rows * self.cols

    @property
    def ids(self) -> np.ndarray:
        """(N,) int64 feature ids, row-major."""
        return np.arange(self.count)

    def grid_rc(self) -> np.ndarray:
        """(N, 2) int64 (row, col) of every feature id."""
        r, c = np.divmod(self.ids, self.cols)
        return np.stack([r, c], axis=1)

    def points(self) -> np.ndarray:
        """(N, 3) float64 circle centres in the target frame (m), row-major ids."""
        rc = self.grid_rc().astype(np.float64)
        x = (rc[:, 1] - (self.cols - 1) / 2) * self.pitch_m
        y = (rc[:, 0] - (self.rows - 1) / 2) * self.pitch_m
        return np.stack([x, y, np.zeros_like(x)], axis=1)

    def to_dict(self) -> dict:
        return {"rows": self.rows, "cols": self.cols, "pitch": self.pitch_m,
                "radius": self.radius_m, "polarity": self.polarity}

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "target") -> "Target":
        if not isinstance(data, dict):
            raise TargetError(f"{source}: expected a mapping with rows, cols, pitch, radius")
        missing = [k for k in ("rows", "cols", "pitch", "radius") if k not in data]
        if missing:
            raise TargetError(f"{source}: missing {', '.join(missing)}")
        unknown = sorted(set(data) - {"rows", "cols", "pitch", "radius", "polarity"})
        if unknown:
            raise TargetError(f"{source}: unknown key(s) {', '.join(unknown)}")
        try:
            return cls(rows=data["rows"], cols=data["cols"], pitch_m=data["pitch"],
                       radius_m=data["radius"], polarity=data.get("polarity", "bright"))
        except TargetError as exc:
            raise TargetError(f"{source}: {exc}") from None


def default_target_path() -> Path:
    """Path of the packaged default target (6 x 6, bright circles)."""
    return Path(str(resources.files("vps_centroid") / "data" / "default_target.yaml"))


#: load-time bounds of a target file (refused with the reason beyond them): the grid's
#: rows and cols, its number of circles, and the lengths (m). Identification and pose
#: cost grow with the number of circles; 100 x 100 is far beyond any printed target.
MAX_GRID_SIDE = 1000
MAX_CIRCLES = 10_000
LENGTH_RANGE_M = (1e-6, 100.0)


def _check_loaded(data, source: str) -> None:
    """Types and bounds of a parsed target file, before :class:`Target` sees it (so an
    error never prints a huge value, and impossible sizes fail at load time)."""
    from .safeio import short_repr

    if not isinstance(data, dict):
        got = "nothing" if data is None else short_repr(data)
        raise TargetError(f"{source}: expected a mapping with rows, cols, pitch, radius, got {got}")
    for key in ("rows", "cols"):
        v = data.get(key)
        if key in data and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_GRID_SIDE):
            raise TargetError(f"{source}: {key} must be a whole number in [1, {MAX_GRID_SIDE}], got {short_repr(v)}")
    if isinstance(data.get("rows"), int) and isinstance(data.get("cols"), int) \
            and data["rows"] * data["cols"] > MAX_CIRCLES:
        raise TargetError(f"{source}: {data['rows']} x {data['cols']} = {data['rows'] * data['cols']} circles, "
                          f"more than the {MAX_CIRCLES} a target may have")
    lo, hi = LENGTH_RANGE_M
    for key in ("pitch", "radius"):
        v = data.get(key)
        if key in data and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                            or not lo <= v <= hi):
            raise TargetError(f"{source}: {key} must be a length > 0 m, from {lo:g} to {hi:g} m, "
                              f"got {short_repr(v)}")
    pol = data.get("polarity", "bright")
    if not isinstance(pol, str):
        raise TargetError(f"{source}: polarity must be one of {POLARITIES}, got {short_repr(pol)}")
    for key in data:
        if not isinstance(key, str):
            raise TargetError(f"{source}: keys must be names, got {short_repr(key)}")
class ImplausibleTargetWarning(UserWarning):
    """A target file that is valid but probably wrong (e.g. millimetres written as metres)."""


#: a pitch above this (m) is more likely millimetres written as metres than a real plate
MAX_PLAUSIBLE_PITCH_M = 1.0
#: a radius above this fraction of the pitch leaves a gap under a tenth of the pitch between
#: neighbours (a radius of half the pitch or more is an error: the circles touch)
MAX_PLAUSIBLE_RADIUS_PER_PITCH = 0.45


def plausibility_warnings(target: Target) -> list[str]:
    """Reasons a valid target is probably a mistake (empty when it looks plausible): a
    pitch over 1 m (``pitch: 30`` meant in mm), or circles nearly touching (radius over
    0.45 pitch; at half the pitch :class:`Target` already refuses it as overlapping)."""
    out = []
    if target.pitch_m > MAX_PLAUSIBLE_PITCH_M:
        out.append(f"pitch {target.pitch_m:g} m is over {MAX_PLAUSIBLE_PITCH_M:g} m: lengths are in metres "
                   f"(did you mean {target.pitch_m / 1000:g} m?)")
    if target.radius_m > MAX_PLAUSIBLE_RADIUS_PER_PITCH * target.pitch_m:
        out.append(f"radius {target.radius_m:g} m is over {MAX_PLAUSIBLE_RADIUS_PER_PITCH:g} x the pitch "
                   f"{target.pitch_m:g} m: neighbouring circles nearly touch and may merge when thresholded")
    return out


def load_target(path: str | Path | None = None) -> Target:
    """Read a target file (YAML: rows, cols, pitch, radius, polarity); None: the default.

    The file is read by :mod:`vps_centroid.safeio` (regular files only, at most 1 MiB of
    UTF-8, no Python tags, aliases expanding to at most 100,000 nodes) and its values are
    bounded (:data:`MAX_GRID_SIDE`, :data:`MAX_CIRCLES`, :data:`LENGTH_RANGE_M`): every
    refusal is a :class:`TargetError` of one line. A plausible-looking mistake (see
    :func:`plausibility_warnings`) gives an :class:`ImplausibleTargetWarning` per reason.
    """
    from .safeio import load_yaml_file

    path = Path(path) if path is not None else default_target_path()
    data = load_yaml_file(path, "target file", TargetError)
    source = f"target file {str(path)!r}"
    _check_loaded(data, source)
    target = Target.from_dict(data, source=source)
    for reason in plausibility_warnings(target):
        warnings.warn(f"{source}: {reason}", ImplausibleTargetWarning, stacklevel=2)
    return target
