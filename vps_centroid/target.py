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
import yaml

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
    A plausible-looking mistake (see :func:`plausibility_warnings`) gives an
    :class:`ImplausibleTargetWarning` per reason."""
    path = Path(path) if path is not None else default_target_path()
    try:
        text = path.read_text()
    except OSError as exc:
        raise TargetError(f"cannot read target file {str(path)!r}: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise TargetError(f"target file {str(path)!r} is not valid YAML: {exc}") from None
    target = Target.from_dict(data, source=f"target file {str(path)!r}")
    for reason in plausibility_warnings(target):
        warnings.warn(f"target file {str(path)!r}: {reason}", ImplausibleTargetWarning, stacklevel=2)
    return target
