"""The effect catalogue: every hardware effect of the seed paper as a small physical model.

Each effect is a frozen dataclass whose fields carry units, validated on construction
(the error names the field and quotes the value). Effects act where they physically act,
in one of five stages of the video chain, applied in this order by
:class:`vps_centroid.sim.simulator.Simulator`:

1. ``lens``   - the true lens: extra distortion the published camera model lacks
   (``lens_distortion``); changes the formed image, not the CameraInfo.
2. ``motion`` - the image moves during formation: per scan line (``line_jitter``) or the
   whole frame (``sync_wobble``, ``slow_drift``, ``dropout``, ``vibration``). The shifts go
   into the summed-area look-ups of :class:`~vps_centroid.sim.formation.Formation`, so a
   shifted line is area-sampled where it lands; nothing perturbs centroids afterwards.
3. ``signal`` - the analog video line in volts: ``gain``, then ``coherent_noise`` added
   along the line at each pixel's time, then ``lowpass`` filtering along the line (the
   cable).
4. ``digitizer`` - ``gray_noise`` added in gray levels.
5. quantization to the output type (always on; section 3.1 is image formation itself).

Volts-to-gray mapping
---------------------
The paper's camera gives 1.5 V peak-to-peak (section 3.2.3.1). Here the video signal above
black, ``v`` (V), maps to 8-bit gray ``g = 255 * v / 1.5 V`` at nominal gain: 1.5 V is full
scale, 1 gray level = 5.88 mV. So ``coherent_noise`` of 15 mV is 2.55 gray levels and of
150 mV is 25.5; ``gain`` of 0.6 Vpp scales the whole signal (plate and circles) by 0.6 / 1.5.
For uint16 output the same 8-bit-scale values are scaled to the bit depth at quantization.

Video timing (RS-170, the paper's cameras): line period 63.556 us, active line 52.656 us
across the image width, 2:1 interlace (even rows in the first field, odd rows 1/59.94 s
later). Pixel ``(i, j)`` of a frame starting at ``t`` is on the line at
``t + (i % 2) * 262.5 * T_line + (i // 2) * T_line + j * T_active / W``.

Randomness
----------
Every stochastic effect takes its own :class:`numpy.random.Generator` and draws *standard*
variates (unit normals, uniforms) that its parameters then scale. The simulator gives each
effect a generator derived from (seed, effect name, occurrence), so the same seed gives the
same draws whatever the other effects or the parameter values: common random numbers.

References
----------
Seed paper sections 2, 3.2.1-3.2.3; R. K. Lenz and R. Y. Tsai, IEEE PAMI 10(5), 1988
(line jitter); EIA RS-170 (video timing).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np
from scipy.signal import lfilter

from ..camera import CameraModel
from ..errors import ParameterError

__all__ = [
    "EFFECTS", "Effect", "VideoTiming", "VOLTS_FULL_SCALE", "gray_to_volts", "volts_to_gray",
    "GrayNoise", "LineJitter", "SyncWobble", "SlowDrift", "Dropout", "Vibration", "Lowpass",
    "Gain", "CoherentNoise", "LensDistortion", "make_effect", "parse_effect",
]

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


def _check(name: str, value, *, lo=None, hi=None, lo_open=False, allow_none=False, integer=False):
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


# -- motion: per scan line ----------------------------------------------------------------
@dataclass(frozen=True)
class LineJitter(Effect):
    """Random horizontal shift of each scan line (horizontal jitter, section 3.2.2).

    Each line ``i`` of a frame is moved by ``d_i`` px, an AR(1) sequence down the frame
    (``d_i = rho d_{i-1} + sqrt(1 - rho^2) sigma e_i``, stationary std ``sigma_px``);
    independent between frames.

    Moves: std of x (binary and weighted; weighted std ~ 0.74 sigma / sqrt(r px) for
    independent lines), std of the binary area (line ends cross pixel centres), a little
    std of binary y; the x std falls with radius (section 3.2.4); not the mean.

    Parameters
    ----------
    sigma_px : float
        Std of a line's shift (px), >= 0.
    line_correlation : float
        Correlation between consecutive lines, in [0, 1).
    """

    name: ClassVar[str] = "line_jitter"
    stage: ClassVar[str] = "motion"
    sigma_px: float = 0.05
    line_correlation: float = 0.0

    def __post_init__(self):
        _check("line_jitter.sigma_px", self.sigma_px, lo=0.0)
        _check("line_jitter.line_correlation", self.line_correlation, lo=0.0)
        if not self.line_correlation < 1.0:
            raise ParameterError(f"line_jitter.line_correlation must be < 1, got {self.line_correlation!r}")

    @property
    def max_shift_px(self) -> float:
        return 6.0 * self.sigma_px

    def line_shifts(self, rng: np.random.Generator, n_lines: int) -> np.ndarray:
        """(H,) float64 shift of each line of one frame (px), clipped at 6 sigma."""
        e = rng.standard_normal(n_lines)
        rho = self.line_correlation
        if rho > 0:
            e[0] /= math.sqrt(1.0 - rho * rho)             # start in the stationary state
            e = lfilter([math.sqrt(1.0 - rho * rho)], [1.0, -rho], e)
        m = self.max_shift_px
        return np.clip(e * self.sigma_px, -m, m)


# -- motion: whole frame ------------------------------------------------------------------
def _check_amplitude_kind(prefix: str, kind: str):
    if kind not in ("peak", "peak_to_peak"):
        raise ParameterError(f"{prefix}.amplitude_kind must be 'peak' or 'peak_to_peak', got {kind!r}")


@dataclass(frozen=True)
class SyncWobble(Effect):
    """Periodic whole-frame shift from synchronisation (section 3.2.2.1 and 3.2.2.3).

    ``dx(t) = a_x sin(2 pi t / T + phi)``, ``dy(t) = a_y sin(2 pi t / T + phi + lag)``.
    Camera-driven sync: period about 5 s (75 images at 15/s), Fig. 5a's "amplitude about
    0.03" read as peak-to-peak; external sync: about 10 s.

    Moves: std of x and y (a sine of peak amplitude a has std a / sqrt 2), a periodic
    autocorrelation with the period, and less reduction by block averaging (Fig. 7) for
    blocks shorter than the period; binary area too, through the sub-pixel phase.

    Parameters
    ----------
    amplitude_x_px, amplitude_y_px : float
        Amplitude (px), >= 0, of the kind ``amplitude_kind``.
    period_s : float
        Period (s), > 0.
    amplitude_kind : {"peak", "peak_to_peak"}
    phase_rad : float or None
        Phase at t = 0; None: drawn uniformly from the effect's generator.
    y_lag_rad : float
        Phase of y behind x.
    """

    name: ClassVar[str] = "sync_wobble"
    stage: ClassVar[str] = "motion"
    amplitude_x_px: float = 0.015
    amplitude_y_px: float = 0.0
    period_s: float = 5.0
    amplitude_kind: str = "peak"
    phase_rad: float | None = None
    y_lag_rad: float = 0.0

    def __post_init__(self):
        _check("sync_wobble.amplitude_x_px", self.amplitude_x_px, lo=0.0)
        _check("sync_wobble.amplitude_y_px", self.amplitude_y_px, lo=0.0)
        _check("sync_wobble.period_s", self.period_s, lo=0.0, lo_open=True)
        _check_amplitude_kind("sync_wobble", self.amplitude_kind)
        _check("sync_wobble.phase_rad", self.phase_rad, allow_none=True)
        _check("sync_wobble.y_lag_rad", self.y_lag_rad)

    @property
    def peak_px(self) -> tuple[float, float]:
        f = 0.5 if self.amplitude_kind == "peak_to_peak" else 1.0
        return self.amplitude_x_px * f, self.amplitude_y_px * f

    @property
    def max_shift_px(self) -> float:
        return max(self.peak_px)

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(F, 2) float64 (dx, dy) px at frame times ``t_s`` (F,) s."""
        u = rng.uniform(0.0, 2.0 * math.pi)
        phi = u if self.phase_rad is None else float(self.phase_rad)
        w = 2.0 * math.pi * np.asarray(t_s, dtype=np.float64) / self.period_s + phi
        ax, ay = self.peak_px
        return np.stack([ax * np.sin(w), ay * np.sin(w + self.y_lag_rad)], axis=1)


@dataclass(frozen=True)
class SlowDrift(Effect):
    """Long-period horizontal drift (U-Matic VCR + time-base corrector, section 3.2.2.4).

    ``dx(t) = a sin(2 pi t / T + phi)``: the paper saw a period of 400 groups of 25 images
    (10,000 frames, "about 12 minutes"), with a phase that differed between playbacks of
    the same tape (so ``phase_rad`` None: random).

    Moves: std of x (a / sqrt 2 over whole periods), autocorrelation significant at every
    lag, the mean of x over runs shorter than the period; block averaging barely helps.

    Parameters
    ----------
    amplitude_px : float
        Peak (or peak-to-peak, see ``amplitude_kind``) drift (px), >= 0.
    period_s : float
        Period (s), > 0.
    amplitude_kind : {"peak", "peak_to_peak"}
    phase_rad : float or None
    """

    name: ClassVar[str] = "slow_drift"
    stage: ClassVar[str] = "motion"
    amplitude_px: float = 0.08
    period_s: float = 10000.0 / 15.0
    amplitude_kind: str = "peak"
    phase_rad: float | None = None

    def __post_init__(self):
        _check("slow_drift.amplitude_px", self.amplitude_px, lo=0.0)
        _check("slow_drift.period_s", self.period_s, lo=0.0, lo_open=True)
        _check_amplitude_kind("slow_drift", self.amplitude_kind)
        _check("slow_drift.phase_rad", self.phase_rad, allow_none=True)

    @property
    def max_shift_px(self) -> float:
        return self.amplitude_px * (0.5 if self.amplitude_kind == "peak_to_peak" else 1.0)

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        u = rng.uniform(0.0, 2.0 * math.pi)
        phi = u if self.phase_rad is None else float(self.phase_rad)
        dx = self.max_shift_px * np.sin(2.0 * math.pi * np.asarray(t_s, dtype=np.float64) / self.period_s + phi)
        return np.stack([dx, np.zeros_like(dx)], axis=1)


@dataclass(frozen=True)
class Dropout(Effect):
    """An interval where the image drops vertically (VCR/TBC, section 3.2.2.4).

    From ``start_s`` for ``duration_s`` the whole frame is moved by ``offset_y_px`` (the
    paper: about 30 s, y about 1.0 px below its average; negative = up the image, smaller
    y). ``start_s`` None: uniform over the recording (it differed between playbacks).

    Moves: mean and std of y over any run containing the interval (a step, not noise);
    nothing in x.

    Parameters
    ----------
    offset_y_px : float
        Shift of y during the interval (px).
    duration_s : float
        Length of the interval (s), > 0.
    start_s : float or None
        Start (s from the first frame), >= 0; None: random within the recording.
    """

    name: ClassVar[str] = "dropout"
    stage: ClassVar[str] = "motion"
    offset_y_px: float = -1.0
    duration_s: float = 30.0
    start_s: float | None = None

    def __post_init__(self):
        _check("dropout.offset_y_px", self.offset_y_px)
        _check("dropout.duration_s", self.duration_s, lo=0.0, lo_open=True)
        _check("dropout.start_s", self.start_s, lo=0.0, allow_none=True)

    @property
    def max_shift_px(self) -> float:
        return abs(self.offset_y_px)

    def window(self, t_s: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
        """(start, end) s of the drop for a recording with frame times ``t_s``."""
        t = np.asarray(t_s, dtype=np.float64)
        u = rng.uniform()
        if self.start_s is not None:
            s = float(self.start_s)
        else:
            t0, t1 = (float(t[0]), float(t[-1])) if t.size else (0.0, 0.0)
            s = t0 + u * max(t1 - t0 - self.duration_s, 0.0)
        return s, s + self.duration_s

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        s, e = self.window(t, rng)
        dy = np.where((t >= s) & (t < e), self.offset_y_px, 0.0)
        return np.stack([np.zeros_like(dy), dy], axis=1)


@dataclass(frozen=True)
class Vibration(Effect):
    """Random whole-frame motion in both axes (Shuttle vibration, a loose cable, sync noise).

    An Ornstein-Uhlenbeck process per axis sampled at the frame times:
    ``d_n = a d_{n-1} + sqrt(1 - a^2) sigma e_n``, ``a = exp(-dt / tau)``; ``tau = 0`` is white.
    Started in its stationary state; clipped at 6 sigma (so the regions can be sized).

    Moves: std of x and y (sigma), an exponential autocorrelation ``exp(-lag dt / tau)``
    and so how much block averaging helps (Fig. 7); binary area through the sub-pixel phase.

    Parameters
    ----------
    sigma_x_px, sigma_y_px : float
        Stationary std per axis (px), >= 0.
    correlation_time_s : float
        tau (s), >= 0.
    """

    name: ClassVar[str] = "vibration"
    stage: ClassVar[str] = "motion"
    sigma_x_px: float = 0.01
    sigma_y_px: float = 0.01
    correlation_time_s: float = 0.0

    def __post_init__(self):
        _check("vibration.sigma_x_px", self.sigma_x_px, lo=0.0)
        _check("vibration.sigma_y_px", self.sigma_y_px, lo=0.0)
        _check("vibration.correlation_time_s", self.correlation_time_s, lo=0.0)

    @property
    def max_shift_px(self) -> float:
        return 6.0 * max(self.sigma_x_px, self.sigma_y_px)

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        e = rng.standard_normal((t.size, 2))
        if self.correlation_time_s > 0 and t.size > 1:
            dt = float(np.median(np.diff(t)))
            a = math.exp(-dt / self.correlation_time_s)
            c = math.sqrt(1.0 - a * a)
            if c > 0:
                e[0] /= c                                   # start in the stationary state
                e = lfilter([c], [1.0, -a], e, axis=0)
        m = self.max_shift_px
        return np.clip(e * np.array([self.sigma_x_px, self.sigma_y_px]), -m, m)


# -- signal: the analog video line --------------------------------------------------------
@dataclass(frozen=True)
class Gain(Effect):
    """Video signal amplitude (section 3.2.3.2): the whole signal scaled by
    ``amplitude_vpp / nominal_vpp`` (1.5 V is full scale, see the module docstring).

    Moves: the gray levels and the contrast (so gray noise matters relatively more); the
    centroids barely (the paper: < 0.004 px from 1.5 down to 0.6 Vpp), since the threshold
    sits midway between the measured levels. Measured on ``camera_sync``: 0.6 Vpp raises
    std x by 0.0014 px and std y by 0.0024 px.

    Parameters
    ----------
    amplitude_vpp : float
        Signal amplitude (V peak-to-peak), > 0.
    nominal_vpp : float
        The camera's own amplitude (1.5 V in the paper), > 0.
    """

    name: ClassVar[str] = "gain"
    stage: ClassVar[str] = "signal"
    amplitude_vpp: float = 1.5
    nominal_vpp: float = 1.5

    def __post_init__(self):
        _check("gain.amplitude_vpp", self.amplitude_vpp, lo=0.0, lo_open=True)
        _check("gain.nominal_vpp", self.nominal_vpp, lo=0.0, lo_open=True)

    def apply_signal(self, volts: np.ndarray, ctx: "LineContext", rng: np.random.Generator) -> np.ndarray:
        return volts * (self.amplitude_vpp / self.nominal_vpp)


WAVEFORMS = ("square", "sawtooth_sweep")


@dataclass(frozen=True)
class CoherentNoise(Effect):
    """Interference on the video signal (section 3.2.3.1): added to the picture and
    disturbing the digitizer's horizontal sync.

    ``square``: a ``frequency_hz`` square wave (the paper's 25 kHz, 10 % duty), high for
    ``duty`` of each cycle; ``sawtooth_sweep``: a sawtooth ramp lasting ``duty`` of each
    cycle whose frequency sweeps from ``sweep_low_hz`` to ``sweep_high_hz`` every
    ``sweep_period_s``, linearly or (``sweep_law="log"``) at equal time per decade (the
    paper's "non-coherent" noise, 100 kHz-10 MHz). The wave runs free of the video timing:
    its phase at the first frame is random (drawn once per recording), and it acts in two
    places:

    1. picture (``apply_signal``, signal stage): each pixel gets the wave's value at its own
       time on the line (:class:`VideoTiming`), in volts, mapped to gray by the module's
       volts-to-gray mapping (1.5 V = 255).
    2. line sync (``line_shifts``, applied with the motion effects' per-line shifts during
       image formation): the digitizer finds each line's start where the falling edge of the
       horizontal sync pulse crosses its slicing level. A noise voltage ``n`` on that edge
       moves the crossing by ``n / slew``, ``slew = 0.8 * sync_amplitude_v / rise`` (a
       linear 10-90 % edge; RS-170: 0.286 V in ~140 ns, 1.63 V/us), so the line is sampled
       late by that time and its content lands ``n / slew * pixel_rate`` px to the left
       (150 mV: 92 ns, 1.12 px at 640 px per 52.66 us; 15 mV: 0.11 px). ``n`` is the wave
       averaged over the rise time, at ``sync_lead_s`` before the line's first active pixel.
       ``rise`` is ``sync_rise_s``, or with ``sync_filter_hz`` (the sync separator's input
       low-pass, single pole) ``sqrt(sync_rise_s**2 + (0.35 / sync_filter_hz)**2)``: 1 MHz
       makes it 377 ns, and 150 mV then moves a hit edge by 3.0 px. Without a PLL
       (``sync_pll_lines=0``) each line starts on its own edge; with one, the line start is
       a first-order loop's response to the edge errors of this and the earlier lines of
       the field (gain ``1 - exp(-1 / sync_pll_lines)`` per line; unity at DC), so the
       shifts are smooth and spread over several lines (150 mV, 5 lines: at most about 0.8 px): a
       blob sees them nearly as a whole shift, whose effect on the centroid grows in
       proportion to the amplitude, rather than as single lines jumping, whose binary pixel
       flips grow as its square root and make ragged blobs.
       Which edges the wave hits: for the 25 kHz square wave ``duty`` of them, in a pattern
       set by the wave's phase against the 15.734 kHz line rate (0.589 cycle per line, 0.17
       per frame: the hit lines change from frame to frame); for the sweep, lines where a
       ramp is under the edge, by the ramp's mean height there.

    Moves: std of x (sync: lines shift; picture: edge pixels inside a pulse cross the
    threshold) and y (picture part, mostly, and the binary y of shifted lines), std of the
    binary area; gray-level std everywhere. The paper: ~0.05 px x, 0.03 px y at 150 mV,
    falling to ~0.02 / 0.01 at 15 mV. Measured with ``vps_analysis videolink --repeats 3``
    (board_sync base, white dots r = 15 px at 220 on 30 blurred by 0.8 px, 36 features, 150
    frames x seeds 3-5, binary; sync_filter_hz 1 MHz, sync_pll_lines 5, log sweep), x / y
    px: square 15 mV 0.0234 / 0.0127, 150 mV 0.0493 / 0.0308; sweep 15 mV 0.0221 / 0.0118,
    150 mV 0.0578 / 0.0235; 0 mV 0.0206 / 0.0110. With the defaults (bare 140 ns edge, no
    PLL, linear sweep) and sharp dots: square 0.0242 / 0.0120 and 0.0333 / 0.0156; sweep
    0.0224 / 0.0095 and 0.0307 / 0.0179. The defaults keep the older behaviour (and its
    images, byte for byte); ``videolink`` documents the choices.

    Parameters
    ----------
    amplitude_mv : float
        Peak-to-peak amplitude (mV), >= 0. 5.88 mV = one 8-bit gray level.
    waveform : {"square", "sawtooth_sweep"}
    frequency_hz : float
        Square-wave frequency (Hz), > 0.
    duty : float
        Fraction of each cycle the pulse/ramp lasts, in (0, 1].
    sweep_low_hz, sweep_high_hz, sweep_period_s : float
        The sawtooth's sweep (Hz, Hz, s), > 0.
    sync_coupling : bool
        Model the sync disturbance (default True); False: picture only.
    sync_amplitude_v : float
        Horizontal sync pulse depth (V), > 0; RS-170 0.286 V (40 IRE of a 1 V-pp composite).
    sync_rise_s : float
        Rise (fall) time of the sync edge (s), > 0; RS-170 ~140 ns.
    sync_lead_s : float
        Time from the sync's leading edge to the first active pixel (s), >= 0; RS-170
        10.9 us blanking - 1.5 us front porch = 9.4 us.
    sync_filter_hz : float or None
        -3 dB bandwidth (Hz, > 0) of the sync separator's input low-pass; None: the slicer
        sees the transmitted edge.
    sync_pll_lines : float
        Time constant (lines, >= 0) of the digitizer's line-lock PLL; 0: every line restarts
        on its own sync edge.
    sweep_law : {"linear", "log"}
        Frequency law of the sawtooth's sweep.

    References
    ----------
    Seed paper section 3.2.3.1; EIA RS-170 (sync depth, edge times, blanking).
    """

    name: ClassVar[str] = "coherent_noise"
    stage: ClassVar[str] = "signal"
    amplitude_mv: float = 50.0
    waveform: str = "square"
    frequency_hz: float = 25.0e3
    duty: float = 0.1
    sweep_low_hz: float = 1.0e5
    sweep_high_hz: float = 1.0e7
    sweep_period_s: float = 1.0
    sync_coupling: bool = True
    sync_amplitude_v: float = 0.286
    sync_rise_s: float = 140e-9
    sync_lead_s: float = 9.4e-6
    sync_filter_hz: float | None = None
    sync_pll_lines: float = 0.0
    sweep_law: str = "linear"

    #: frequency laws of the sawtooth's sweep
    SWEEP_LAWS: ClassVar[tuple] = ("linear", "log")
    #: samples of the wave averaged over the sync edge's rise time
    _EDGE_SAMPLES: ClassVar[int] = 16
    #: PLL warm-up before a field's first image line, in loop time constants
    _PLL_WARMUP: ClassVar[float] = 8.0

    def __post_init__(self):
        _check("coherent_noise.amplitude_mv", self.amplitude_mv, lo=0.0)
        if not isinstance(self.sync_coupling, (bool, np.bool_)):
            raise ParameterError(f"coherent_noise.sync_coupling must be true or false, got {self.sync_coupling!r}")
        _check("coherent_noise.sync_amplitude_v", self.sync_amplitude_v, lo=0.0, lo_open=True)
        _check("coherent_noise.sync_rise_s", self.sync_rise_s, lo=0.0, lo_open=True)
        _check("coherent_noise.sync_lead_s", self.sync_lead_s, lo=0.0)
        _check("coherent_noise.sync_filter_hz", self.sync_filter_hz, lo=0.0, lo_open=True, allow_none=True)
        _check("coherent_noise.sync_pll_lines", self.sync_pll_lines, lo=0.0)
        if self.waveform not in WAVEFORMS:
            raise ParameterError(f"coherent_noise.waveform must be one of {WAVEFORMS}, got {self.waveform!r}")
        if self.sweep_law not in self.SWEEP_LAWS:
            raise ParameterError(f"coherent_noise.sweep_law must be one of {self.SWEEP_LAWS}, "
                                 f"got {self.sweep_law!r}")
        _check("coherent_noise.frequency_hz", self.frequency_hz, lo=0.0, lo_open=True)
        _check("coherent_noise.duty", self.duty, lo=0.0, lo_open=True, hi=1.0)
        _check("coherent_noise.sweep_low_hz", self.sweep_low_hz, lo=0.0, lo_open=True)
        _check("coherent_noise.sweep_high_hz", self.sweep_high_hz, lo=0.0, lo_open=True)
        _check("coherent_noise.sweep_period_s", self.sweep_period_s, lo=0.0, lo_open=True)
        if self.sweep_high_hz < self.sweep_low_hz:
            raise ParameterError(f"coherent_noise.sweep_high_hz ({self.sweep_high_hz!r}) must be >= "
                                 f"sweep_low_hz ({self.sweep_low_hz!r})")

    def cycles(self, t_s: np.ndarray) -> np.ndarray:
        """Wave phase in cycles at absolute times ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.waveform == "square":
            return t * self.frequency_hz
        ts, f0, f1 = self.sweep_period_s, self.sweep_low_hz, self.sweep_high_hz
        k = np.floor(t / ts)
        tau = t - k * ts
        if self.sweep_law == "log" and f1 > f0:
            # f(tau) = f0 (f1 / f0)^(tau / ts): equal time per decade
            el = math.log(f1 / f0)
            return k * (f0 * ts * (f1 / f0 - 1.0) / el) + f0 * ts / el * np.expm1(el * tau / ts)
        per_sweep = f0 * ts + 0.5 * (f1 - f0) * ts
        return k * per_sweep + f0 * tau + 0.5 * (f1 - f0) * tau * tau / ts

    def wave_volts(self, t_s: np.ndarray, phase_cycles: float = 0.0) -> np.ndarray:
        """The interference (V) at absolute times ``t_s`` (s)."""
        ph = np.mod(self.cycles(t_s) + phase_cycles, 1.0)
        a = self.amplitude_mv * 1e-3
        if self.waveform == "square":
            return np.where(ph < self.duty, a, 0.0)
        return np.where(ph < self.duty, a * ph / self.duty, 0.0)

    def apply_signal(self, volts: np.ndarray, ctx: "LineContext", rng: np.random.Generator) -> np.ndarray:
        phase = ctx.phase(self, rng)
        return volts + self.wave_volts(ctx.frame_start_s + ctx.pixel_times_s, phase)

    @property
    def sync_edge_rise_s(self) -> float:
        """10-90 % rise time (s) of the sync edge as the slicer sees it: ``sync_rise_s``, or
        with the separator's input filter ``sqrt(sync_rise_s**2 + (0.35 / sync_filter_hz)**2)``
        (rise times of cascaded stages add in quadrature; 0.35 / f is a single pole's)."""
        if self.sync_filter_hz is None:
            return self.sync_rise_s
        return math.hypot(self.sync_rise_s, 0.35 / self.sync_filter_hz)

    @property
    def sync_slew_v_per_s(self) -> float:
        """Slew rate of the sync edge at its slicing level (V/s): a linear edge covering
        10-90 % of the sync depth in the rise time, ``0.8 * sync_amplitude_v / sync_edge_rise_s``."""
        return 0.8 * self.sync_amplitude_v / self.sync_edge_rise_s

    def max_sync_shift_px(self, timing: VideoTiming, width: int) -> float:
        """Largest line shift (px) the sync disturbance can cause at this pixel rate."""
        if not self.sync_coupling:
            return 0.0
        return self.amplitude_mv * 1e-3 / self.sync_slew_v_per_s * timing.pixel_rate_hz(width)

    def sync_times_s(self, ctx: "LineContext") -> np.ndarray:
        """(H,) absolute time (s) of each image row's sync edge (its slicing-level crossing)."""
        return ctx.frame_start_s + ctx.pixel_times_s[:, 0] - self.sync_lead_s

    def sync_errors_px(self, sync_times_s: np.ndarray, phase_cycles: float, timing: VideoTiming,
                       width: int) -> np.ndarray:
        """Line-start error (px, > 0 = content moves right) of sync edges at absolute times
        ``sync_times_s`` (s): ``-(mean noise over the edge's rise) / slew * pixel_rate``."""
        k = self._EDGE_SAMPLES
        offs = ((np.arange(k) + 0.5) / k - 0.5) * self.sync_edge_rise_s       # across the edge
        t = np.asarray(sync_times_s, dtype=np.float64)
        n = self.wave_volts(t[..., None] + offs, phase_cycles).mean(axis=-1)
        return -n / self.sync_slew_v_per_s * timing.pixel_rate_hz(width)

    def line_shifts(self, ctx: "LineContext", rng: np.random.Generator) -> np.ndarray:
        """(H,) float64 horizontal shift (px, > 0 = right) of each row of the frame starting
        at ``ctx.frame_start_s``: the sync error of the row's own edge
        (:meth:`sync_errors_px`), or with ``sync_pll_lines`` the PLL's response to the errors
        of this and all earlier lines of the field. Uses the same random phase as
        :meth:`apply_signal`."""
        H, W = ctx.pixel_times_s.shape
        if not self.sync_coupling or self.amplitude_mv == 0.0:
            return np.zeros(H)
        phase = ctx.phase(self, rng)
        st = self.sync_times_s(ctx)
        if self.sync_pll_lines == 0.0:
            return self.sync_errors_px(st, phase, ctx.timing, W)
        # first-order loop: the line start moves by g of the error seen on each line
        T = ctx.timing.line_period_s
        g = -math.expm1(-1.0 / self.sync_pll_lines)
        warm = int(math.ceil(self._PLL_WARMUP * self.sync_pll_lines))
        out = np.empty(H)
        for rows in ((np.arange(0, H, 2), np.arange(1, H, 2)) if ctx.timing.interlaced else (np.arange(H),)):
            if rows.size == 0:
                continue
            # the h-syncs run on through blanking: the field's lines and the ``warm`` before it
            t = st[rows[0]] + T * np.arange(-warm, rows.size)
            e = self.sync_errors_px(t, phase, ctx.timing, W)
            out[rows] = lfilter([g], [1.0, g - 1.0], e)[warm:]
        return out


@dataclass(frozen=True)
class Lowpass(Effect):
    """Frequency attenuation of a long video cable (section 3.2.3.3).

    A first-order (RC) low-pass along each line at the pixel rate of
    :class:`VideoTiming`, -3 dB at ``cutoff_hz``; or, from ``cable_length_m``, at
    ``5e8 / L`` Hz (an order-of-magnitude rule for unequalised twisted pair: about 5 MHz
    per 100 m; the paper's 700 ft = 213 m gives 2.3 MHz). Give one of the two.

    Moves: blurs edges along x only and delays them (a constant x offset of
    ``(1 - alpha) / alpha`` px, about ``f_pixel / (2 pi f_c)``, in the mean); repeatability
    barely (the paper: < 0.007 px; measured on ``camera_sync`` with 213 m: +0.0003 px in x,
    +0.0005 px in y).

    Parameters
    ----------
    cutoff_hz : float or None
        -3 dB frequency (Hz), > 0.
    cable_length_m : float or None
        Cable length (m), > 0.
    """

    name: ClassVar[str] = "lowpass"
    stage: ClassVar[str] = "signal"
    cutoff_hz: float | None = None
    cable_length_m: float | None = None

    def __post_init__(self):
        _check("lowpass.cutoff_hz", self.cutoff_hz, lo=0.0, lo_open=True, allow_none=True)
        _check("lowpass.cable_length_m", self.cable_length_m, lo=0.0, lo_open=True, allow_none=True)
        if (self.cutoff_hz is None) == (self.cable_length_m is None):
            raise ParameterError("lowpass needs exactly one of cutoff_hz or cable_length_m, got "
                                 f"cutoff_hz={self.cutoff_hz!r}, cable_length_m={self.cable_length_m!r}")

    @property
    def effective_cutoff_hz(self) -> float:
        return float(self.cutoff_hz) if self.cutoff_hz is not None else 5.0e8 / float(self.cable_length_m)

    def apply_signal(self, volts: np.ndarray, ctx: "LineContext", rng: np.random.Generator) -> np.ndarray:
        fp = ctx.timing.pixel_rate_hz(volts.shape[1])
        alpha = 1.0 - math.exp(-2.0 * math.pi * self.effective_cutoff_hz / fp)
        zi = ((1.0 - alpha) * volts[:, :1])                # start settled on each line's first value
        out, _ = lfilter([alpha], [1.0, -(1.0 - alpha)], volts, axis=1, zi=zi)
        return out


# -- digitizer ----------------------------------------------------------------------------
@dataclass(frozen=True)
class GrayNoise(Effect):
    """Gray-level noise (section 3.2.1, Fig. 3): independent Gaussian noise per pixel and
    frame whose std falls linearly with intensity,
    ``sigma(g) = sigma_gray + slope_per_gray * (g - reference_gray)`` (clipped at 0).
    The paper: about 1 gray level or less, decreasing from gray 55 to 245.

    Moves: the per-pixel temporal std (Fig. 3), the binary area's std (pixels near the
    threshold flip) and slightly the centroids' std; not their means.

    Parameters
    ----------
    sigma_gray : float
        Std at ``reference_gray`` (8-bit gray levels), >= 0.
    slope_per_gray : float
        Change of std per gray level (any sign; the paper's trend is negative).
    reference_gray : float
        8-bit gray level where the std is ``sigma_gray``, in [0, 255].
    """

    name: ClassVar[str] = "gray_noise"
    stage: ClassVar[str] = "digitizer"
    sigma_gray: float = 0.8
    slope_per_gray: float = 0.0
    reference_gray: float = 128.0

    def __post_init__(self):
        _check("gray_noise.sigma_gray", self.sigma_gray, lo=0.0)
        _check("gray_noise.slope_per_gray", self.slope_per_gray)
        _check("gray_noise.reference_gray", self.reference_gray, lo=0.0, hi=255.0)

    def sigma_at(self, gray) -> np.ndarray:
        """Noise std (gray levels) at 8-bit gray level(s) ``gray``."""
        return np.maximum(self.sigma_gray + self.slope_per_gray * (np.asarray(gray, np.float64)
                                                                   - self.reference_gray), 0.0)

    def apply_gray(self, gray: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        e = rng.standard_normal(gray.shape, dtype=np.float32)
        if self.slope_per_gray == 0.0:
            return gray + e * np.float32(self.sigma_gray)
        return gray + e * self.sigma_at(gray).astype(np.float32)


# -- lens ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class LensDistortion(Effect):
    """Radial/tangential distortion of the true lens not in the published model (section 2).

    The plumb_bob coefficients are *added* to the camera model's when forming the image
    (the CameraInfo keeps the model's), so centroids land where the real lens puts them and
    an analysis that trusts the model sees the difference.

    Moves: the mean positions (a static, position-dependent bias growing with distance
    from the principal point) and so the pose; not the repeatability.

    Parameters
    ----------
    k1, k2, p1, p2, k3 : float
        OpenCV plumb_bob coefficients (dimensionless, normalized image coordinates).
    """

    name: ClassVar[str] = "lens_distortion"
    stage: ClassVar[str] = "lens"
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self):
        for n in ("k1", "k2", "p1", "p2", "k3"):
            _check(f"lens_distortion.{n}", getattr(self, n))

    def distort(self, camera: CameraModel) -> CameraModel:
        d = tuple(float(a) + b for a, b in zip(camera.dist[:5], (self.k1, self.k2, self.p1, self.p2, self.k3)))
        return CameraModel(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy, d,
                           camera.rectified)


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


#: catalogue name -> class (names fixed by DESIGN.md)
EFFECTS: dict[str, type] = {cls.name: cls for cls in (
    GrayNoise, LineJitter, SyncWobble, SlowDrift, Dropout, Vibration, Lowpass, Gain, CoherentNoise,
    LensDistortion)}


def make_effect(name: str, **params) -> Effect:
    """Build a catalogue effect by name; unknown names or fields raise ParameterError."""
    if name not in EFFECTS:
        raise ParameterError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECTS))}")
    cls = EFFECTS[name]
    known = {f.name for f in fields(cls)}
    bad = sorted(set(params) - known)
    if bad:
        raise ParameterError(f"effect {name} has no parameter {', '.join(bad)}; parameters: "
                             f"{', '.join(sorted(known))}")
    return cls(**params)


def _parse_value(text: str):
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        v = float(text)
    except ValueError:
        return text.strip()
    return v


def parse_effect(spec: str) -> tuple[str, dict]:
    """``"NAME:param=value,param=value"`` (or ``NAME`` alone) -> (name, params).

    Examples
    --------
    >>> parse_effect("line_jitter:sigma_px=0.05,line_correlation=0.2")
    ('line_jitter', {'sigma_px': 0.05, 'line_correlation': 0.2})
    """
    name, _, rest = spec.partition(":")
    name = name.strip()
    params = {}
    for part in filter(None, (p.strip() for p in rest.replace(";", ",").split(","))):
        key, eq, val = part.partition("=")
        if not eq or not key.strip():
            raise ParameterError(f"effect parameter must be param=value, got {part!r} in {spec!r}")
        params[key.strip()] = _parse_value(val)
    if name not in EFFECTS:
        raise ParameterError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECTS))}")
    return name, params
