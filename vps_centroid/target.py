"""The planar target: a grid of circles (rectangular, asymmetric or hexagonal), with
optional marker dots.

Target frame (DESIGN.md): origin at the centre of the grid, x along increasing column,
y along increasing row, z = x cross y. Feature ids are row-major from row 0, column 0.

Grid types (``grid:`` in the target file), each a set of *sites* on an integer lattice of
(row, position column); ids count the sites row by row, left to right:

``rectangular`` (default)
    ``rows x cols`` circles, ``pitch`` apart along rows and columns; site (r, c) for every
    r < rows, c < cols.
``asymmetric``
    OpenCV's asymmetric circles grid, ``patternSize = (cols, rows)``: ``rows`` rows of
    ``cols`` circles; circle j of row i sits at position column ``2 j + i % 2``, i.e. at
    (x, y) = ((2 j + i % 2) pitch, i pitch) from OpenCV's first circle, where ``pitch`` is
    OpenCV's ``squareSize`` (the distance between neighbouring rows; circles in one row
    are 2 pitch apart, diagonal neighbours sqrt(2) pitch). Ids are OpenCV's order
    ``i * cols + j``. OpenCV puts its origin at circle 0; ours is the grid centre,
    ((cols - 0.5) pitch, (rows - 1) pitch / 2) from it.
``hexagonal``
    BoofCV's ``CIRCLE_HEXAGONAL`` layout, ``numRows = rows``, ``numCols = cols``: of the
    ``rows x cols`` positions, BoofCV's row b holds circles at columns ``b % 2, b % 2 + 2,
    ...``, so a 24 x 28 grid has 336 circles; ``pitch`` is BoofCV's ``shapeDistance``, the
    distance between neighbouring centres (x step pitch/2 per position column, y step
    pitch sin 60 deg per row). BoofCV's layout has y up (its row 0 is the bottom row of the
    printed sheet; measured on its photos, where only this reading fits without a mirror
    image); ours has row 0 at the top, so our row r is BoofCV's row ``rows - 1 - r`` and a
    circle sits where ``rows - 1 - r + col`` is even. Ids are row-major from our row 0.
    The origin is the grid centre, as BoofCV's.

Markers (``markers:``): a larger dot or a hollow dot (a donut) at a site, given by its
(row, position column). A marker fixes the labelling (rotation and offset of a partial
or symmetric view) and is never a feature: its id exists but is never reported.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import TargetError

__all__ = ["Target", "Marker", "load_target", "default_target_path", "POLARITIES", "GRIDS", "plausibility_warnings",
           "ImplausibleTargetWarning"]

POLARITIES = ("bright", "dark")
GRIDS = ("rectangular", "asymmetric", "hexagonal")
_MARKER_KEYS = ("row", "col", "radius", "inner_radius")


def _length(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float, np.floating, np.integer))
            and math.isfinite(value) and value > 0)


@dataclass(frozen=True)
class Marker:
    """A marker dot at a grid site: larger than the others, or hollow (a donut).

    Parameters
    ----------
    row, col : int
        The site (row, position column; :meth:`Target.grid_rc`).
    radius_m : float or None
        Outer radius (m); None: the target's circle radius.
    inner_radius_m : float
        Radius of the hole (m); 0 for a solid dot.
    """

    row: int
    col: int
    radius_m: float | None = None
    inner_radius_m: float = 0.0

    @property
    def hollow(self) -> bool:
        return self.inner_radius_m > 0

    def to_dict(self) -> dict:
        out = {"row": int(self.row), "col": int(self.col)}
        if self.radius_m is not None:
            out["radius"] = float(self.radius_m)
        if self.hollow:
            out["inner_radius"] = float(self.inner_radius_m)
        return out


@dataclass(frozen=True)
class Target:
    """A grid of circles of one radius (module docstring: grid types and markers).

    Parameters
    ----------
    rows, cols : int
        Grid size, both >= 1 and at least 4 circles (asymmetric, hexagonal: >= 2 each).
    pitch_m : float
        Centre-to-centre distance (m) as the grid type defines it; the nearest
        neighbours must be more than 2 * radius_m apart.
    radius_m : float
        Circle radius (m), > 0.
    polarity : {"bright", "dark"}
        ``bright``: light circles on a dark plate (the paper's target).
    grid : {"rectangular", "asymmetric", "hexagonal"}
    markers : tuple of Marker
        Marker dots (never features).
    """

    rows: int
    cols: int
    pitch_m: float
    radius_m: float
    polarity: str = "bright"
    grid: str = "rectangular"
    markers: tuple = ()

    def __post_init__(self):
        for name in ("rows", "cols"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise TargetError(f"target {name} must be a whole number >= 1, got {value!r}")
        if self.grid not in GRIDS:
            raise TargetError(f"target grid must be one of {GRIDS}, got {self.grid!r}")
        if self.grid != "rectangular" and min(self.rows, self.cols) < 2:
            raise TargetError(f"a {self.grid} grid needs rows and cols >= 2, got {self.rows} x {self.cols}")
        if self.rows * self.cols < 4 or len(self._sites) < 4:
            raise TargetError(f"target needs at least 4 circles, got {self.rows} x {self.cols}")
        for name in ("pitch_m", "radius_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) or value <= 0:
                raise TargetError(f"target {name.removesuffix('_m')} must be a length > 0 m, got {value!r}")
        if self.neighbour_m <= 2 * self.radius_m:
            raise TargetError(
                f"target circles overlap: neighbours {self.neighbour_m:g} m apart <= diameter "
                f"{2 * self.radius_m} m (pitch {self.pitch_m} m, {self.grid} grid)"
            )
        if self.polarity not in POLARITIES:
            raise TargetError(f"target polarity must be one of {POLARITIES}, got {self.polarity!r}")
        if not isinstance(self.markers, tuple):
            object.__setattr__(self, "markers", tuple(self.markers))
        seen = set()
        for m in self.markers:
            if not isinstance(m, Marker):
                raise TargetError(f"target markers must be Marker objects, got {m!r}")
            if (m.row, m.col) not in self._site_index:
                raise TargetError(f"marker at row {m.row!r}, col {m.col!r} is not a site of the "
                                  f"{self.rows} x {self.cols} {self.grid} grid")
            if (m.row, m.col) in seen:
                raise TargetError(f"two markers at row {m.row}, col {m.col}")
            seen.add((m.row, m.col))
            outer = self.radius_m if m.radius_m is None else m.radius_m
            if not _length(outer):
                raise TargetError(f"marker radius must be a length > 0 m, got {m.radius_m!r}")
            if outer + self.radius_m >= self.neighbour_m:
                raise TargetError(f"marker at row {m.row}, col {m.col} (radius {outer} m) overlaps its "
                                  f"neighbours {self.neighbour_m:g} m away")
            if m.inner_radius_m and not (_length(m.inner_radius_m) and m.inner_radius_m < outer):
                raise TargetError(f"marker inner_radius must be in (0, radius {outer}) m, got {m.inner_radius_m!r}")
        if len(self._sites) - len(self.markers) < 4:
            raise TargetError("target needs at least 4 circles that are not markers")

    @property
    def _sites(self) -> np.ndarray:
        cached = self.__dict__.get("_sites_cache")
        if cached is None:
            r, c = np.mgrid[: self.rows, : self.cols * (2 if self.grid == "asymmetric" else 1)]
            r, c = r.ravel(), c.ravel()
            if self.grid != "rectangular":
                # hexagonal: BoofCV counts rows from the bottom of the sheet (y up), we from
                # the top, so a circle sits where BoofCV's row (rows - 1 - r) + col is even
                parity = (self.rows - 1) % 2 if self.grid == "hexagonal" else 0
                keep = (r + c + parity) % 2 == 0
                r, c = r[keep], c[keep]
            cached = np.stack([r, c], axis=1).astype(np.int64)
            cached.setflags(write=False)
            object.__setattr__(self, "_sites_cache", cached)
        return cached

    @property
    def _site_index(self) -> dict:
        cached = self.__dict__.get("_index_cache")
        if cached is None:
            cached = {(int(r), int(c)): k for k, (r, c) in enumerate(self._sites)}
            object.__setattr__(self, "_index_cache", cached)
        return cached

    @property
    def position_cols(self) -> int:
        """Position columns of the site lattice (cols; 2 cols for ``asymmetric``)."""
        return self.cols * (2 if self.grid == "asymmetric" else 1)

    @property
    def step_m(self) -> tuple:
        """(x, y) distance (m) between neighbouring position columns and rows."""
        if self.grid == "hexagonal":
            return (0.5 * self.pitch_m, self.pitch_m * math.sqrt(3.0) / 2.0)
        return (self.pitch_m, self.pitch_m)

    @property
    def neighbour_m(self) -> float:
        """Distance between nearest neighbouring circle centres (m)."""
        return self.pitch_m * (math.sqrt(2.0) if self.grid == "asymmetric" else 1.0)

    def id_of(self, row: int, col: int) -> int:
        """Feature id of the site (row, position column); -1 when there is none."""
        return self._site_index.get((int(row), int(col)), -1)

    @property
    def marker_ids(self) -> np.ndarray:
        """(M,) int64 ids of the marker sites (never features)."""
        return np.array([self.id_of(m.row, m.col) for m in self.markers], dtype=np.int64)

    @property
    def feature_ids(self) -> np.ndarray:
        """(N - M,) int64 ids of the circles that are features (all but the markers)."""
        return np.setdiff1d(self.ids, self.marker_ids)

    @property
    def count(self) -> int:
        """Number of circle sites (features and markers)."""
        return len(self._sites)

    @property
    def ids(self) -> np.ndarray:
        """(N,) int64 feature ids, row-major."""
        return np.arange(self.count)

    def grid_rc(self) -> np.ndarray:
        """(N, 2) int64 (row, position column) of every feature id (for a rectangular
        grid the column; module docstring for the other grid types)."""
        return np.array(self._sites)

    def points(self) -> np.ndarray:
        """(N, 3) float64 circle centres in the target frame (m), row-major ids."""
        rc = self.grid_rc().astype(np.float64)
        sx, sy = self.step_m
        x = (rc[:, 1] - (self.position_cols - 1) / 2) * sx
        y = (rc[:, 0] - (self.rows - 1) / 2) * sy
        return np.stack([x, y, np.zeros_like(x)], axis=1)

    def radii_m(self) -> np.ndarray:
        """(N, 2) float64 outer and inner radius (m) of every site (inner 0: solid)."""
        out = np.zeros((self.count, 2))
        out[:, 0] = self.radius_m
        for m in self.markers:
            k = self.id_of(m.row, m.col)
            out[k] = (self.radius_m if m.radius_m is None else m.radius_m, m.inner_radius_m)
        return out

    def to_dict(self) -> dict:
        out = {"rows": self.rows, "cols": self.cols, "pitch": self.pitch_m,
               "radius": self.radius_m, "polarity": self.polarity}
        if self.grid != "rectangular":
            out["grid"] = self.grid
        if self.markers:
            out["markers"] = [m.to_dict() for m in self.markers]
        return out

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "target") -> "Target":
        if not isinstance(data, dict):
            raise TargetError(f"{source}: expected a mapping with rows, cols, pitch, radius")
        missing = [k for k in ("rows", "cols", "pitch", "radius") if k not in data]
        if missing:
            raise TargetError(f"{source}: missing {', '.join(missing)}")
        unknown = sorted(set(data) - {"rows", "cols", "pitch", "radius", "polarity", "grid", "markers"})
        if unknown:
            raise TargetError(f"{source}: unknown key(s) {', '.join(map(str, unknown))}")
        try:
            return cls(rows=data["rows"], cols=data["cols"], pitch_m=data["pitch"],
                       radius_m=data["radius"], polarity=data.get("polarity", "bright"),
                       grid=data.get("grid", "rectangular"), markers=_markers_from(data.get("markers")))
        except TargetError as exc:
            raise TargetError(f"{source}: {exc}") from None


def _markers_from(items) -> tuple:
    """Markers from the target file's ``markers:`` list of {row, col, radius, inner_radius}."""
    if items is None:
        return ()
    if not isinstance(items, list):
        raise TargetError(f"markers must be a list of {{row, col, radius, inner_radius}}, got {items!r}")
    out = []
    for item in items:
        if not isinstance(item, dict) or "row" not in item or "col" not in item:
            raise TargetError(f"each marker needs row and col, got {item!r}")
        unknown = sorted(set(item) - set(_MARKER_KEYS))
        if unknown:
            raise TargetError(f"marker: unknown key(s) {', '.join(map(str, unknown))}")
        for key in ("row", "col"):
            v = item[key]
            if isinstance(v, bool) or not isinstance(v, int):
                raise TargetError(f"marker {key} must be a whole number, got {v!r}")
        inner = item.get("inner_radius", 0.0)
        if inner != 0 and not _length(inner):
            raise TargetError(f"marker inner_radius must be a length > 0 m, got {inner!r}")
        out.append(Marker(item["row"], item["col"], item.get("radius"), float(inner)))
    return tuple(out)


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
