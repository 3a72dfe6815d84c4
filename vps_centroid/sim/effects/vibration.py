"""``vibration``: see :class:`Vibration` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.signal import butter, lfilter, sosfilt

from ...errors import ParameterError
from ._base import Effect, FitPlan, GapModel, check

__all__ = ['Vibration']

#: the band-limited option: Butterworth order, and its warm-up (cycles of the lowest frequency)
BAND_ORDER = 4
BAND_WARMUP_CYCLES = 20


@dataclass(frozen=True)
class Vibration(Effect):
    """Random whole-frame motion in both axes (Shuttle vibration, a loose cable, sync noise).

    An Ornstein-Uhlenbeck process per axis sampled at the frame times:
    ``d_n = a d_{n-1} + sqrt(1 - a^2) sigma e_n``, ``a = exp(-dt / tau)``; ``tau = 0`` is white.
    Started in its stationary state; clipped at 6 sigma (so the regions can be sized).

    Band-limited option (off by default: ``band_high_hz = 0`` keeps the process above, draw
    for draw): with ``band_high_hz > 0`` the motion is white noise through a 4th-order
    Butterworth band-pass ``[band_low_hz, band_high_hz]`` (a low-pass when ``band_low_hz =
    0``), run causally from a warm-up of :data:`BAND_WARMUP_CYCLES` cycles of its lowest
    frequency (so it starts stationary) and scaled so that ``sigma`` is its stationary std
    (the filter's impulse-response energy, not the draw's own std). A mount's resonance, a
    robot's servo band: a motion with no power outside a band, which the white +
    Ornstein-Uhlenbeck form (power at every frequency) cannot be.

    Moves: std of x and y (sigma), an exponential autocorrelation ``exp(-lag dt / tau)``
    and so how much block averaging helps (Fig. 7); binary area through the sub-pixel phase.

    Parameters
    ----------
    sigma_x_px, sigma_y_px : float
        Stationary std per axis (px), >= 0.
    correlation_time_s : float
        tau (s), >= 0; 0 with the band-limited option.
    band_low_hz, band_high_hz : float
        The band-limited option's pass band (Hz), >= 0; band_low_hz < band_high_hz, below half
        the frame rate; band_high_hz = 0 (the default) is off.
    """

    name: ClassVar[str] = "vibration"
    stage: ClassVar[str] = "motion"
    sigma_x_px: float = 0.01
    sigma_y_px: float = 0.01
    correlation_time_s: float = 0.0
    band_low_hz: float = 0.0
    band_high_hz: float = 0.0

    def __post_init__(self):
        check("vibration.sigma_x_px", self.sigma_x_px, lo=0.0)
        check("vibration.sigma_y_px", self.sigma_y_px, lo=0.0)
        check("vibration.correlation_time_s", self.correlation_time_s, lo=0.0)
        check("vibration.band_low_hz", self.band_low_hz, lo=0.0)
        check("vibration.band_high_hz", self.band_high_hz, lo=0.0)
        if self.band_high_hz > 0 and not self.band_low_hz < self.band_high_hz:
            raise ParameterError(f"vibration.band_low_hz must be < band_high_hz, got {self.band_low_hz!r} "
                                 f">= {self.band_high_hz!r}")
        if self.band_high_hz == 0 and self.band_low_hz > 0:
            raise ParameterError(f"vibration.band_low_hz needs band_high_hz > 0 (the band-limited option), "
                                 f"got band_low_hz={self.band_low_hz!r} with band_high_hz=0")
        if self.band_high_hz > 0 and self.correlation_time_s > 0:
            raise ParameterError("vibration.correlation_time_s must be 0 with the band-limited option "
                                 f"(band_high_hz={self.band_high_hz!r}): the band sets the spectrum")

    @property
    def max_shift_px(self) -> float:
        return 6.0 * max(self.sigma_x_px, self.sigma_y_px)

    def to_dict(self) -> dict:
        """The fields, without the band-limited option's when it is off: a recording's
        ``/ground_truth/config`` (and ``bags/``) stays byte-identical to before the option."""
        d = super().to_dict()
        if self.band_high_hz == 0 and self.band_low_hz == 0:
            del d["band_low_hz"], d["band_high_hz"]
        return d

    def band_filter(self, fps: float):
        """The band-limited option's filter at ``fps`` (second-order sections) and its output's
        stationary std for unit white input."""
        nyq = fps / 2.0
        if not self.band_high_hz < nyq:
            raise ParameterError(f"vibration.band_high_hz must be below half the frame rate ({nyq:.6g} Hz), "
                                 f"got {self.band_high_hz!r}")
        if self.band_low_hz > 0:
            sos = butter(BAND_ORDER, [self.band_low_hz / nyq, self.band_high_hz / nyq], btype="band", output="sos")
        else:
            sos = butter(BAND_ORDER, self.band_high_hz / nyq, btype="low", output="sos")
        n = self._warmup(fps)
        imp = np.zeros(8 * n)
        imp[0] = 1.0
        return sos, float(np.sqrt(np.sum(sosfilt(sos, imp) ** 2)))

    def _warmup(self, fps: float) -> int:
        f0 = self.band_low_hz if self.band_low_hz > 0 else self.band_high_hz
        return int(math.ceil(BAND_WARMUP_CYCLES * fps / f0))

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        if self.band_high_hz > 0:
            return self._band_shifts(t, rng)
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

    def _band_shifts(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0 / 15.0
        fps = 1.0 / dt
        sos, gain = self.band_filter(fps)
        n0 = self._warmup(fps)
        e = sosfilt(sos, rng.standard_normal((n0 + t.size, 2)), axis=0)[n0:] / gain
        m = self.max_shift_px
        return np.clip(e * np.array([self.sigma_x_px, self.sigma_y_px]), -m, m)


# -- gap diagnosis ------------------------------------------------------------------------
def _proxy(px, params):
    """Whole-frame shifts; fitted as a white part plus an Ornstein-Uhlenbeck part
    (``white_fraction`` of the variance), each the catalogue's Vibration with its own draws."""
    F, N = px.t.size, px.W.shape[1]
    wf = float(params.get("white_fraction", 0.0))
    if wf > 0.0:
        sx, sy = float(params["sigma_x_px"]), float(params["sigma_y_px"])
        cor = Vibration(sigma_x_px=sx * math.sqrt(1 - wf), sigma_y_px=sy * math.sqrt(1 - wf),
                        correlation_time_s=float(params["correlation_time_s"]))
        wh = Vibration(sigma_x_px=sx * math.sqrt(wf), sigma_y_px=sy * math.sqrt(wf), correlation_time_s=0.0)
        sh = cor.frame_shifts(px.t, px.rng("vibration")) + wh.frame_shifts(px.t, px.rng("vibration", 1))
        return np.broadcast_to(sh[:, None, :], (F, N, 2)).copy()
    return px.frame_shift_displacement(Vibration(**px.fields_of(Vibration, params)), "vibration")


def _fit(fc):
    """Start each axis's sigma from the excess common-mode std; fit log sigma x, y, log tau
    and the logit of the white fraction (two components: a chain can have both, as
    board_sync does)."""
    base_cm = np.exp(np.array([fc.base_stat(k) for k in ("cm_std_x", "cm_std_y")]))
    rec_cm = np.exp(np.array([fc.rec_stat(k) for k in ("cm_std_x", "cm_std_y")]))
    ex = np.sqrt(np.maximum(rec_cm ** 2 - base_cm ** 2, 1e-8))
    x0 = np.array([math.log(ex[0]), math.log(ex[1]), math.log(0.3), 0.0])

    def unpack(v):
        # white_fraction is the white part's share of the variance (the same on both axes)
        wf = float(1.0 / (1.0 + math.exp(-v[3])))
        return {"sigma_x_px": float(math.exp(v[0])), "sigma_y_px": float(math.exp(v[1])),
                "correlation_time_s": float(math.exp(v[2])), "white_fraction": wf}
    opts = {"maxfev": 30 * len(x0) + 20, "xatol": 0.02, "fatol": 0.01}
    # scipy's default first simplex moves a zero start by 0.00025: the white-fraction logit
    # (started at 0) would never leave 0.5; steps of 0.3 in log sigma / tau, 1.5 in the logit
    st = np.array([0.3, 0.3, 0.5, 1.5])
    opts["initial_simplex"] = np.vstack([x0] + [x0 + np.eye(len(x0))[i] * st[i] for i in range(len(x0))])
    return FitPlan(x0, unpack, options=opts)


#: the correlation time counts as beyond a tenth of a block only when it is this many of its
#: standard errors (the fit's, :meth:`FitContext.log_se`) beyond it: board_sync's 1.2 s fits
#: 1.7-2.6 s from recording to recording, against a threshold of 2.5 s at 1,500 frames
TAU_SE_Z = 2.0


def _cannot_tell(params, fc):
    """A random motion's correlation time must be well inside a block: ``cannot tell`` when
    the fitted tau is beyond ``fc.tau_per_block`` of a block by more than ``TAU_SE_Z`` of its
    standard errors (a tau the data holds within reach of the threshold is not a slow motion
    the recording shows)."""
    tau = float(params["correlation_time_s"])
    lim = fc.tau_per_block * fc.block_s
    if not (tau > lim and 1.0 - float(params.get("white_fraction", 0.0)) > 0.2):
        return None
    se = fc.log_se("vibration", params, "correlation_time_s") if hasattr(fc, "log_se") else float("nan")
    lo = tau * math.exp(-TAU_SE_Z * se) if math.isfinite(se) else tau
    if not lo > lim:
        return None
    band = f" (within {TAU_SE_Z:g} standard errors: >= {lo:.3g} s)" if math.isfinite(se) else ""
    return {"effects": ["vibration", "sync_wobble", "slow_drift"],
            "reason": f"a slow whole-frame motion (correlation time {tau:.3g} s{band} against "
                      f"{fc.block_s:.3g} s time blocks): random vibration, a sync wobble of a "
                      f"period this long and a drift look alike here",
            # blocks long enough for tau, and for cycles_per_block cycles of the period that
            # looks alike (2 pi tau) or of a wobble fitted beside it
            "seconds": fc.n_blocks * 1.1 * max(tau / fc.tau_per_block, fc.cycles_per_block * 2 * math.pi * tau,
                                               *[fc.cycles_per_block * p for p in fc.wobble_periods_s])}


def _words(p):
    f = "{:.3g}".format
    return (f"random whole-frame vibration, std {f(p['sigma_x_px'])} px in x and "
            f"{f(p['sigma_y_px'])} px in y; {100 * p.get('white_fraction', 0.0):.0f} % of its "
            f"variance white (frame to frame), the rest with a correlation time of "
            f"{f(p['correlation_time_s'])} s")


EFFECT = Vibration
#: held out by time blocks (correlation times well below a block)
GAP = GapModel(kind="centroid", stats=("cm_std", "adev", "acf", "psd", "std_x", "std_y"), split="time",
               fit=_fit, proxy=_proxy, cannot_tell=_cannot_tell, words=_words)
