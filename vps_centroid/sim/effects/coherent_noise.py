"""``coherent_noise``: see :class:`CoherentNoise` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.signal import lfilter

from ...errors import ParameterError
from ._base import Effect, FitPlan, GapModel, LineContext, VideoTiming, check

__all__ = ['CoherentNoise', 'WAVEFORMS']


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
        check("coherent_noise.amplitude_mv", self.amplitude_mv, lo=0.0)
        if not isinstance(self.sync_coupling, (bool, np.bool_)):
            raise ParameterError(f"coherent_noise.sync_coupling must be true or false, got {self.sync_coupling!r}")
        check("coherent_noise.sync_amplitude_v", self.sync_amplitude_v, lo=0.0, lo_open=True)
        check("coherent_noise.sync_rise_s", self.sync_rise_s, lo=0.0, lo_open=True)
        check("coherent_noise.sync_lead_s", self.sync_lead_s, lo=0.0)
        check("coherent_noise.sync_filter_hz", self.sync_filter_hz, lo=0.0, lo_open=True, allow_none=True)
        check("coherent_noise.sync_pll_lines", self.sync_pll_lines, lo=0.0)
        if self.waveform not in WAVEFORMS:
            raise ParameterError(f"coherent_noise.waveform must be one of {WAVEFORMS}, got {self.waveform!r}")
        if self.sweep_law not in self.SWEEP_LAWS:
            raise ParameterError(f"coherent_noise.sweep_law must be one of {self.SWEEP_LAWS}, "
                                 f"got {self.sweep_law!r}")
        check("coherent_noise.frequency_hz", self.frequency_hz, lo=0.0, lo_open=True)
        check("coherent_noise.duty", self.duty, lo=0.0, lo_open=True, hi=1.0)
        check("coherent_noise.sweep_low_hz", self.sweep_low_hz, lo=0.0, lo_open=True)
        check("coherent_noise.sweep_high_hz", self.sweep_high_hz, lo=0.0, lo_open=True)
        check("coherent_noise.sweep_period_s", self.sweep_period_s, lo=0.0, lo_open=True)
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


# -- gap diagnosis ------------------------------------------------------------------------
def _screen(zs, fc):
    """A candidate when the noise is coherent along the lines (``line_coherence`` or
    ``hcorr``) and a single-frequency wave is found on the plate (``fc.find_wave``)."""
    coh_z = max(zs.get("line_coherence", 0.0), zs.get("hcorr", 0.0))
    wave = fc.find_wave() if coh_z > 3.0 else None
    if wave is not None:
        return True, ""
    if coh_z > 3.0:
        lo, hi = fc.wave_range_hz
        return False, (f"interference along the lines ({fc.zt('line_coherence')}, {fc.zt('hcorr')}) but no "
                       f"single frequency in {lo:.0f}-{hi:.0f} Hz: a swept (sawtooth_sweep) or broadband "
                       f"interference, not fitted by this version")
    return False, (f"not fitted: no sign in this recording (noise along the lines as "
                   f"predicted: {fc.zt('line_coherence')}, {fc.zt('hcorr')})")


def _fit(fc):
    """Frequency and duty read from the plate (the even blocks only) and fixed; the log
    amplitude by a bounded search within a factor 4 of the plate's pulse height."""
    w = fc.wave
    f_w, d_w = float(w.frequency_hz), float(w.duty)
    x0 = np.array([math.log(max(w.amplitude_mv, 0.05))])
    note = (f"a wave along the lines: {f_w:.6g} Hz, duty {d_w:.3g}, pulse {w.amplitude_mv:.3g} mV read from the "
            f"plate (periodogram {w.snr:.0f}x its noise); fitted as the catalogue's square wave")
    if w.ramp_corr > 0.8:
        note += " (the folded pulse rises like a ramp: a sawtooth would fit it better)"

    def unpack(v):
        return {"amplitude_mv": float(math.exp(v[0])), "waveform": "square", "frequency_hz": f_w, "duty": d_w}
    return FitPlan(x0, unpack, method="bounded", bounds=(x0[0] - math.log(4.0), x0[0] + math.log(4.0)),
                   options={"xatol": 0.005, "maxiter": 25}, note=note)


def _words(p):
    return (f"interference along the video lines: a {p['amplitude_mv']:.3g} mV square wave at "
            f"{p['frequency_hz']:.6g} Hz, duty {p['duty']:.2g}")


EFFECT = CoherentNoise
GAP = GapModel(kind="signal", stats=("line_coherence", "hcorr"), split="time", fit=_fit, screen=_screen,
               words=_words,
               split_text="alternating time blocks (even fit, odd held out; the wave's frequency, duty and "
                          "amplitude from the even blocks only, each frame's phase read from its own plate rows)")
