"""Shared parts of the effect modules: the Effect base class, parameter checks, the video
timing and the volts-to-gray mapping (see the package docstring)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Callable, ClassVar

import numpy as np

from ...errors import ParameterError

__all__ = ["Effect", "VideoTiming", "LineContext", "VOLTS_FULL_SCALE", "gray_to_volts", "volts_to_gray", "check",
           "check_amplitude_kind", "GapModel", "FitPlan"]

#: Video signal (V above black) that maps to full scale (8-bit 255) at nominal gain.
VOLTS_FULL_SCALE = 1.5


def gray_to_volts(gray):
    """8-bit-scale gray level -> video volts above black (1.5 V = 255)."""
    return np.asarray(gray, dtype=np.float64) * (VOLTS_FULL_SCALE / 255.0)


def volts_to_gray(volts):
    """Video volts above black -> 8-bit-scale gray level (255 = 1.5 V)."""
    return np.asarray(volts, dtype=np.float64) * (255.0 / VOLTS_FULL_SCALE)


@dataclass(frozen=True)
class VideoTiming:
    """Scan timing of the video line (RS-170 defaults).

    Attributes
    ----------
    line_period_s : float
        Time from one line to the next (s).
    active_line_s : float
        Duration of the active (imaged) part of a line (s), spread over the image width.
    interlaced : bool
        2:1 interlace: even rows in field 1, odd rows in field 2, half a frame later.
    lines_per_frame : float
        525 for RS-170.
    """

    line_period_s: float = 63.5556e-6
    active_line_s: float = 52.6556e-6
    interlaced: bool = True
    lines_per_frame: float = 525.0

    def pixel_times(self, height: int, width: int) -> np.ndarray:
        """(H, W) float64 time of each pixel from the start of the frame (s)."""
        i = np.arange(height)
        if self.interlaced:
            line_t = (i % 2) * (self.lines_per_frame / 2.0) * self.line_period_s + (i // 2) * self.line_period_s
        else:
            line_t = i * self.line_period_s
        return line_t[:, None] + np.arange(width)[None, :] * (self.active_line_s / width)

    def pixel_rate_hz(self, width: int) -> float:
        """Pixel sampling rate along the line (Hz)."""
        return width / self.active_line_s


def check(name: str, value, *, lo=None, hi=None, lo_open=False, allow_none=False, integer=False):
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    if integer and int(value) != value:
        raise ParameterError(f"{name} must be a whole number, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ParameterError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise ParameterError(f"{name} must be <= {hi}, got {value!r}")



def check_amplitude_kind(prefix: str, kind: str):
    if kind not in ("peak", "peak_to_peak"):
        raise ParameterError(f"{prefix}.amplitude_kind must be 'peak' or 'peak_to_peak', got {kind!r}")



class Effect:
    """Base of the catalogue: ``name`` (catalogue key), ``stage`` (see module docstring)."""

    name: ClassVar[str] = ""
    stage: ClassVar[str] = ""

    @property
    def max_shift_px(self) -> float:
        """Largest image shift (px) this effect can cause (motion effects)."""
        return 0.0

    def to_dict(self) -> dict:
        return {"name": self.name, **{f.name: getattr(self, f.name) for f in fields(self)}}



@dataclass
class LineContext:
    """What signal effects need about the frame being formed (not part of the public API)."""

    timing: VideoTiming
    frame_start_s: float
    pixel_times_s: np.ndarray
    phases: dict = field(default_factory=dict)

    def phase(self, effect: Effect, rng: np.random.Generator) -> float:
        """A random phase (cycles) per effect instance, drawn once per recording."""
        key = id(effect)
        if key not in self.phases:
            self.phases[key] = float(rng.uniform())
        return self.phases[key]


# -- the effect's model in the gap diagnosis ----------------------------------------------
@dataclass
class FitPlan:
    """How the gap diagnosis fits one effect (returned by a :class:`GapModel`'s ``fit``).

    Attributes
    ----------
    x0 : array
        Initial guess of the free (fitted) coordinates, from a direct estimate on the data.
    unpack : callable(v) -> dict
        Free coordinates -> the effect's parameters (the identifiable ones fitted, the rest
        fixed from the direct estimate); derived quantities for reports may be added.
    method : {"nelder-mead", "bounded", "bracket", "none"}
        Nelder-Mead on all coordinates; a bounded 1-D search within ``bounds``; a 1-D
        bracketed search from ``bracket`` (kept only when it improves on ``x0``); or none
        (``x0`` as it is).
    bounds : (lo, hi) for ``bounded``
    bracket : (a, b) for ``bracket``
    options : dict, the optimizer's options
    note : str, a remark for the report (a confounder, a trend, no significant step, ...)
    """

    x0: np.ndarray
    unpack: Callable
    method: str = "nelder-mead"
    bounds: tuple | None = None
    bracket: tuple | None = None
    options: dict = field(default_factory=dict)
    note: str = ""


class RenderedModel:
    """A gap model measured by rendering, for effects no fast proxy captures (JPEG, a blur):
    each baseline replica is simulated again with the fitted effect (the same seed: the same
    gray-noise draws) and its change of positions and areas against the replica itself is
    the model. Cached per replica on its proxy's ``shared`` dict under ``name``, keyed by
    ``key(params)``. ``proxy``, ``area_proxy`` and ``pixel_proxy`` are a :class:`GapModel`'s
    (``pixel_proxy``: the rendered replica itself, whose pixel statistics replace the
    replica's own: JPEG's noise correlation along lines, a flicker's levels)."""

    def __init__(self, name: str, key: Callable, own_phase: bool = False):
        #: own_phase: render at the fitted pose, the recording's own sub-pixel phases (an effect
        #: whose centroid shift depends on each circle's phase against the pixels and moves in
        #: time: a breathing blur), not the replica's random offset
        self.name, self.key, self.own_phase = name, key, own_phase

    def render(self, fc, effect, params, extra=()) -> None:
        """Render every replica with ``effect`` (after the ``extra`` effects: the noise a JPEG
        quantized away) once per ``key(params)``."""
        k = self.key(params)
        for px, rep in zip(fc.proxies, fc.replicas):
            cache = px.shared.setdefault(self.name, {})
            if k not in cache:
                obs = fc.simulate_replica(px.seed, tuple(extra) + (effect,), **(
                    {"phase_jitter": False} if self.own_phase else {}))
                dxy = obs.xy - rep.xy
                if self.own_phase:
                    # the static part is the two phases' quantization bias, not the effect's
                    dxy = dxy - np.nanmean(dxy, 0)
                cache[k] = (np.nan_to_num(dxy), np.nan_to_num(obs.area - rep.area), obs)

    def _rendered(self, px, params):
        return getattr(px, "shared", {}).get(self.name, {}).get(self.key(params))

    def proxy(self, px, params):
        """The replica's own displacement under the effect (zero before the fit rendered it)."""
        d = self._rendered(px, params)
        return np.zeros((px.t.size, len(px.ids), 2)) if d is None else d[0]

    def area_proxy(self, px, params):
        """The replica's own change of the areas (None before the fit rendered it)."""
        d = self._rendered(px, params)
        return None if d is None else d[1]

    def pixel_proxy(self, px, params):
        """The rendered replica (its pixel statistics are the model's; None before the fit)."""
        d = self._rendered(px, params)
        return None if d is None else d[2]


@dataclass(frozen=True)
class GapModel:
    """An effect's model in the gap diagnosis (``vps_analysis.gap``; nothing here imports it).

    Attributes
    ----------
    kind : {"centroid", "signal", "measured", "none"}
        ``centroid``: moves feature positions, modelled by ``proxy`` on the baseline
        replicas' positions; ``signal``: acts on the video line, modelled by short renders of
        the simulator (pixel statistics); ``measured``: measured from the recording into the
        baseline, never fitted; ``none``: not identifiable (``not_fitted`` says why).
    stats : tuple of str
        Signature statistics (name prefixes) the effect moves; it is fitted only when one of
        them stands out of the baseline (screening).
    split : {"time", "features"}
        Its held-out split: alternating time blocks, or a checkerboard of features.
    split_text : str
        The split in words where the effect's own is more specific than the selection's.
    fit : callable(fc) -> FitPlan
        Initial guess, bounds and identifiable parameters, given the diagnosis's fit context
        (``fc``: the recording's residual common mode, direct estimators, statistics).
    proxy : callable(px, params) -> (F, N, 2) px, optional
        Displacement of every feature in one replica (``px``: the replica's proxy helper, with
        its times, line weights, camera, pose and standard draws); checked against the full
        simulation in ``test/gap/test_proxy.py``.
    static : bool
        The displacement differs between features in the block means (the spatial statistics
        move): a lens, not a motion.
    periodic : {"", "wobble", "drift"}
        A periodic common mode: the two roles are told apart by physics (period, axes,
        waveform), not by the ranking.
    min_features_per_split : int
        A spatial split needs this many features of each colour (0: no need).
    cannot_tell : callable(fit, fc) -> dict or None, optional
        What a recording this short cannot tell apart for a fit of this effect (``effects``,
        ``reason``, ``seconds_needed``).
    unseen : callable(fc) -> dict or None, optional
        When the recording is otherwise ``unexplained``: what of this effect its features
        cannot show (``effects``, ``reason`` with the smallest magnitude they show and what
        would do, ``seconds``: NaN), or None when they show what matters of it.
    screen : callable(zs, fc) -> (bool, str), optional
        A screening rule of its own (signal effects): (candidate?, the reason when not).
    not_fitted : str
        Why ``measured`` / ``none`` effects are not fitted.
    words : callable(params) -> str, optional
        The fitted effect in plain words, for the report.
    area_proxy : callable(px, params) -> (F, N) px^2 or None, optional
        The change of every feature's binary area in one replica (a centroid-kind effect that
        also changes the circles' size or edges: JPEG, a breathing blur); None: the areas are
        the replica's own.
    pixel_proxy : callable(px, params) -> Observations or None, optional
        A replica rendered with the effect (:class:`RenderedModel`), whose pixel-domain
        statistics replace the replica's own in the model (an effect that changes the
        pixels' statistics: JPEG's noise correlation, a flicker's frame levels); None: the
        replica's own.
    """

    kind: str = "none"
    stats: tuple = ()
    split: str = "time"
    split_text: str = ""
    fit: Callable | None = None
    proxy: Callable | None = None
    static: bool = False
    periodic: str = ""
    min_features_per_split: int = 0
    cannot_tell: Callable | None = None
    unseen: Callable | None = None
    screen: Callable | None = None
    not_fitted: str = ""
    words: Callable | None = None
    area_proxy: Callable | None = None
    pixel_proxy: Callable | None = None
