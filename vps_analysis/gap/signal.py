"""Signal-stage effects in the gap diagnosis: ``lowpass`` and ``coherent_noise``.

Both act on the analog video line and barely move centroids, so they are fitted on the
pixel-domain statistics of :mod:`vps_analysis.gap.measure` (plus, for ``coherent_noise``,
the centroid and area motion it causes), through the simulator itself:

Pixel model
    For a candidate (``Lowpass(cutoff_hz)``, ``CoherentNoise(amplitude_mv, ...)``) a few
    frame pairs of the baseline scene are rendered by :class:`vps_centroid.sim.simulator.Simulator`
    with the effect and without it (an identity ``Gain``, so both take the simulator's
    whole-line path), with the same seed (common random numbers: the same gray-noise draws),
    and measured with the recording's own pixel probe; the differences of the pixel
    statistics are added to each baseline replica's. ``edge_ratio`` is computed on the
    selection's own circles, so a feature split holds edges out.

Coherent interference, direct estimate (:func:`estimate_wave`)
    The plate rows kept by :func:`~vps_analysis.gap.measure.measure` are searched for a wave
    running along the video lines: each pixel has its time on the line
    (:class:`~vps_centroid.sim.effects.VideoTiming`, RS-170 interlace), so a wave
    ``w(f t + psi)`` makes the plate residual's Fourier sum ``A(f) = sum r exp(-2 pi i f t)``
    peak at its frequency (a periodogram over 2 kHz - 1 MHz, each frame's unknown phase
    removed by summing powers; the row sums are zero-padded FFTs interpolated in f). The
    frame phases ``arg A`` fold every kept frame onto one cycle, giving the waveform
    (pulse level, duty, the start of the pulse) and each frame's phase. The phases of frames
    in between follow from the measured advance per frame. Only the catalogue's square wave
    is fitted; the swept sawtooth has no single frequency and is reported as not fitted.

Centroids under coherent interference
    A table of centroid and area displacements is rendered noise-free through the simulator
    at the recording's frame phases (rounded to 1/512 cycle; at most 256 phases) at a
    reference amplitude and scaled linearly with the amplitude (the sync line shifts are
    exactly linear, the picture part nearly: checked in ``test/gap/test_proxy.py``). The
    interference also inflates the baseline's gray noise, measured by the §3.2.1 method
    (per-pixel std over time includes the changing pulse pattern): the model removes that
    part from the gray noise of its renders and scales the replicas' own centroid and area
    scatter by the ratio of the noise std (weighted centroids are linear in the noise).

References
----------
Seed paper sections 3.2.1 (gray-level noise), 3.2.3.1 (coherent noise), 3.2.3.3 (cable).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize

from vps_centroid.errors import RecordingError
from vps_centroid.extract import ExtractOptions, extract, gray_levels
from vps_centroid.identify import identify
from vps_centroid.sim.effects import REGISTRY, CoherentNoise, Gain, GrayNoise, Lowpass, VideoTiming, volts_to_gray
from vps_centroid.sim.effects.lowpass import minus3db_hz
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator

from .measure import Observations, _PixelProbe, measure
from .signature import flog, stat_info

__all__ = ["SIGNAL_EFFECTS", "PhasedCoherentNoise", "WaveEstimate", "estimate_wave", "SignalModel",
           "lowpass_minus3db_hz"]



def signal_effects() -> tuple:
    """The signal-stage effects the gap fits (``GAP.kind == "signal"``), from the registry."""
    return tuple(n for n, g in REGISTRY.items() if g is not None and g.kind == "signal")


SIGNAL_EFFECTS = signal_effects()
#: frequency range searched for a coherent wave (Hz) and grid step
WAVE_RANGE_HZ = (2.0e3, 1.0e6)
WAVE_STEP_HZ = 10.0
#: a wave is found when its periodogram peak is this many times the noise expectation
WAVE_SNR = 25.0
#: harmonics of the folded waveform matched to read each frame's phase
HARMONICS = 16
#: reference amplitude (mV) of the centroid displacement table
A_REF_MV = 20.0
#: frame pairs rendered per selection for the pixel model
PAIRS = 8
#: pixel statistics measured into the baseline (its levels are the recording's): a signal
#: effect's model leaves them as the baseline has them
LEVEL_STATS = ("plate_level", "circle_level")


@dataclass(frozen=True)
class PhasedCoherentNoise(CoherentNoise):
    """The catalogue's ``coherent_noise`` with a given wave phase at each frame's start
    (``frame_phases[n]``, cycles, frame ``n`` of a run at ``fps``) instead of a random
    phase running at the wave's frequency: renders the recording's own frame phases.
    Everything else (picture part, sync line shifts) is the catalogue's code."""

    frame_phases: tuple = ()
    fps: float = 15.0

    def _set(self, ctx):
        n = int(round(ctx.frame_start_s * self.fps))
        ph = self.frame_phases[n % len(self.frame_phases)] if self.frame_phases else 0.0
        ctx.phases[id(self)] = float((ph - float(self.cycles(np.array(ctx.frame_start_s)))) % 1.0)

    def apply_signal(self, volts, ctx, rng):
        self._set(ctx)
        return super().apply_signal(volts, ctx, rng)

    def line_shifts(self, ctx, rng):
        self._set(ctx)
        return super().line_shifts(ctx, rng)


@dataclass(frozen=True)
class WaveEstimate:
    """A coherent wave found along the video lines.

    Attributes
    ----------
    frequency_hz : float
    duty : float, fraction of the cycle the pulse lasts
    amplitude_mv : float, pulse height (mV; 5.88 mV = 1 gray level)
    snr : float, periodogram peak over its noise expectation
    ramp_corr : float, correlation of the folded pulse with a ramp (~1: a sawtooth)
    phases : (F,) float64, wave phase (cycles) at each frame's start
    profile : (64,) float64, folded waveform (gray above the plate)
    """

    frequency_hz: float
    duty: float
    amplitude_mv: float
    snr: float
    ramp_corr: float
    phases: np.ndarray
    profile: np.ndarray

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "duty": self.duty, "amplitude_mv": self.amplitude_mv,
                "snr": self.snr, "ramp_corr": self.ramp_corr}


def _residuals(pr: dict) -> np.ndarray:
    data = pr["data"].astype(np.float64)
    m = pr["mask"]
    mu = (data * m).sum((1, 2)) / max(m.sum(), 1)
    return np.where(m[None], data - mu[:, None, None], 0.0)


def _fourier(r: np.ndarray, pt: np.ndarray, f: float) -> np.ndarray:
    """(P,) complex sum of r (P, R, W) * exp(-2 pi i f pt)."""
    e = np.exp(-2j * math.pi * f * pt)
    return np.einsum("prw,rw->p", r, e)


def estimate_wave(obs: Observations, timing: VideoTiming | None = None,
                  f_range=WAVE_RANGE_HZ, fit_blocks=None) -> WaveEstimate | None:
    """Find a coherent wave along the lines in the recording's kept plate rows (None: none).

    See the module docstring. Frequency, waveform and amplitude come from the kept frames
    inside ``fit_blocks`` ((start, stop) frame ranges; default all); the phases of all
    ``obs.n_frames`` frames are returned (every kept frame's read from its own rows at that
    frequency, the others advanced from the nearest kept one).
    """
    pr = obs.plate_rows
    if pr is None or pr["data"].shape[0] < 4 or pr["mask"].sum() < 1000:
        return None
    fit_idx = np.arange(pr["frames"].size)
    if fit_blocks is not None:
        fr_ = pr["frames"]
        inb = np.zeros(fr_.size, bool)
        for a, b in fit_blocks:
            inb |= (fr_ >= a) & (fr_ < b)
        fit_idx = np.flatnonzero(inb)
        if fit_idx.size < 4:
            return None
    timing = timing or VideoTiming()
    W, H = obs.image_size
    pt = timing.pixel_times(H, W)[pr["rows"]]
    r_all = _residuals(pr)
    m = pr["mask"]
    npix = float(m.sum())
    sig2 = float(np.mean([np.sum(x * x) / npix for x in r_all[: min(16, len(r_all))]]))
    if sig2 <= 0:
        return None
    P = r_all.shape[0]
    Pf = fit_idx.size
    pick = fit_idx[np.unique(np.linspace(0, Pf - 1, min(8, Pf)).round().astype(int))]
    fp = timing.pixel_rate_hz(W)
    N = 16384
    freqs = np.arange(f_range[0], min(f_range[1], 0.45 * fp), WAVE_STEP_HZ)
    fb = freqs / fp * N
    i0 = np.floor(fb).astype(int)
    w = fb - i0
    t0 = pt[:, 0]
    power = np.zeros(freqs.size)
    for p in pick:
        spec = np.fft.rfft(r_all[p], n=N, axis=1)                    # (R, N/2+1), row start at t0
        for a in range(0, freqs.size, 8192):
            sl = slice(a, a + 8192)
            Rf = spec[:, i0[sl]] * (1 - w[sl]) + spec[:, i0[sl] + 1] * w[sl]
            A = np.sum(Rf * np.exp(-2j * math.pi * np.outer(t0, freqs[sl])), axis=0)
            power[sl] += np.abs(A) ** 2
    snr_all = power / (len(pick) * sig2 * npix)
    k = int(np.argmax(snr_all))
    if not snr_all[k] >= WAVE_SNR:
        return None
    f_pk = freqs[k]
    # a pulse train's harmonics are nearly as strong as its fundamental: take the lowest
    # subharmonic that carries at least half the peak's power
    for d in range(8, 1, -1):
        fs = f_pk / d
        if fs < f_range[0]:
            continue
        j = int(round((fs - freqs[0]) / WAVE_STEP_HZ))
        lo, hi = max(j - 3, 0), min(j + 4, freqs.size)
        if hi > lo and snr_all[lo:hi].max() >= 0.5 * snr_all[k]:
            k = lo + int(np.argmax(snr_all[lo:hi]))
            f_pk = freqs[k]
            break
    sub = r_all[fit_idx[np.unique(np.linspace(0, Pf - 1, min(32, Pf)).round().astype(int))]]

    def negp(f):
        return -float(np.sum(np.abs(_fourier(sub, pt, f)) ** 2))
    res = optimize.minimize_scalar(negp, bounds=(f_pk - 2 * WAVE_STEP_HZ, f_pk + 2 * WAVE_STEP_HZ),
                                   method="bounded", options={"xatol": 0.01})
    f = float(res.x)
    snr = -float(res.fun) / (sub.shape[0] * sig2 * npix)
    # per-frame phases: first from the fundamental, then by matching the folded waveform's
    # first HARMONICS harmonics (a pulse's timing sits in its edges, i.e. the harmonics)
    rm = r_all[:, m]                                                    # (P, Npix)
    ptm = pt[m]
    kk = np.arange(1, HARMONICS + 1)
    arg = 2 * math.pi * f * np.outer(ptm, kk)                           # (Npix, K)
    A = rm @ np.cos(arg) - 1j * (rm @ np.sin(arg))                      # (P, K) sum r exp(-2 pi i k f t)
    theta = np.angle(A[:, 0]) / (2 * math.pi)
    nb = 256
    sel = fit_idx[np.unique(np.linspace(0, Pf - 1, min(96, Pf)).round().astype(int))]
    uc = (np.arange(nb) + 0.5) / nb
    for _ in range(2):
        u = np.mod(f * ptm[None] + theta[sel, None], 1.0)
        b = np.minimum((u * nb).astype(int), nb - 1)
        cnt = np.bincount(b.ravel(), minlength=nb)
        prof = np.bincount(b.ravel(), weights=rm[sel].ravel(), minlength=nb) / np.maximum(cnt, 1)
        ck = (prof[None, :] * np.exp(-2j * math.pi * kk[:, None] * uc[None, :])).mean(1)     # (K,)
        dgrid = np.linspace(-0.03, 0.03, 121)
        cand = theta[:, None] + dgrid[None, :]                                                 # (P, G)
        score = np.real(np.einsum("pk,k,pgk->pg", A, np.conj(ck),
                                  np.exp(-2j * math.pi * cand[:, :, None] * kk[None, None, :])))
        j = np.clip(np.argmax(score, 1), 1, dgrid.size - 2)
        y0, y1, y2 = (score[np.arange(P), j + o] for o in (-1, 0, 1))
        den = y0 - 2 * y1 + y2
        off = np.where(den < 0, 0.5 * (y0 - y2) / np.where(den < 0, den, -1.0), 0.0)
        theta = theta + dgrid[j] + off * (dgrid[1] - dgrid[0])
    u = np.mod(f * ptm[None] + theta[sel, None], 1.0)
    nb = 256
    b = np.minimum((u * nb).astype(int), nb - 1)
    cnt = np.bincount(b.ravel(), minlength=nb)
    prof = np.bincount(b.ravel(), weights=rm[sel].ravel(), minlength=nb) / np.maximum(cnt, 1)
    lo_lvl = float(np.median(prof))
    hi_lvl = float(prof.max())
    thr = 0.5 * (lo_lvl + hi_lvl)
    above = prof > thr
    if above.all() or not above.any():
        return None
    # the longest circular run above the half level: the pulse
    st = np.flatnonzero(above & ~np.roll(above, 1))
    runs = []
    for i in st:
        L = 0
        while above[(i + L) % nb] and L < nb:
            L += 1
        runs.append((L, int(i)))
    L, s0 = max(runs)
    if L < 6:
        return None
    e = s0 + L - 1
    inside = [(s0 + q) % nb for q in range(3, L - 3)] or [s0]
    hi_lvl = float(np.mean(prof[inside]))
    span = max(hi_lvl - lo_lvl, 1e-12)
    # edge positions (bins) as the integral of the edge: exact for any edge shape's mid-point
    w0 = s0 - 4
    x_start = w0 + float(np.sum((hi_lvl - prof[np.arange(w0, s0 + 4) % nb]) / span))
    w1 = e - 3
    x_end = w1 + float(np.sum((prof[np.arange(w1, e + 5) % nb] - lo_lvl) / span))
    u_start = x_start / nb
    duty = float(np.clip((x_end - x_start) / nb, 1.0 / nb, 1.0))
    amp_gray = (hi_lvl - lo_lvl) / float(obs.gray_scale)         # image units -> 8-bit levels
    ramp = float(np.corrcoef(np.arange(len(inside)), prof[inside])[0, 1]) if len(inside) > 3 else 0.0
    amp_mv = amp_gray * 1e3 / float(volts_to_gray(1.0))
    psi_kept = np.mod(theta - u_start, 1.0)
    # phases of every frame: kept frames measured, others advanced by the measured step
    fr = pr["frames"]
    nxt = np.flatnonzero(np.diff(fr) == 1)
    if nxt.size:
        dd = np.mod(psi_kept[nxt + 1] - psi_kept[nxt] + 0.5, 1.0) - 0.5
        ref = float(np.angle(np.mean(np.exp(2j * math.pi * dd))) / (2 * math.pi))
        step = ref + float(np.median(np.mod(dd - ref + 0.5, 1.0) - 0.5))
    else:
        step = math.modf(f / obs.fps)[0]
    allf = np.arange(obs.n_frames)
    near = np.clip(np.searchsorted(fr, allf), 0, fr.size - 1)
    alt = np.clip(near - 1, 0, fr.size - 1)
    near = np.where(np.abs(fr[alt] - allf) < np.abs(fr[near] - allf), alt, near)
    phases = np.mod(psi_kept[near] + (allf - fr[near]) * step, 1.0)
    return WaveEstimate(f, duty, amp_mv, snr, ramp, phases, prof)


def lowpass_minus3db_hz(cutoff_hz: float, width: int, timing: VideoTiming | None = None) -> float:
    """The -3 dB frequency (Hz) of the catalogue's ``Lowpass(cutoff_hz)`` as the simulator
    applies it (:func:`vps_centroid.sim.effects.lowpass.minus3db_hz`, the effect module's own)."""
    return minus3db_hz(cutoff_hz, width, timing)


def _unclipped(level: float, sigma: float, pulse: float, full: float = 255.0) -> float:
    """Fraction of the pixels at ``level`` (8-bit gray, noise ``sigma``) that a pulse
    ``pulse`` gray high leaves under full scale: the share of the wave's variance their
    measured noise holds (1 on a plate at 30; 0.03 for 1.7 gray on circles at 255)."""
    if sigma <= 0:
        return 1.0 if level + pulse < full else 0.0
    return float(0.5 * math.erfc((level + pulse - full) / (sigma * math.sqrt(2.0))))


def _scene_gate(sc: Scene) -> float:
    """The extraction's contrast gate (8-bit levels) for renders of scene ``sc``: the
    recording passed it at these levels (with :func:`~vps_analysis.gap.measure.measure`'s
    adaptive gate), so its renders must too; a 20-level scene's histogram modes read 18.7-20.7
    from frame to frame against the default gate of 20 (the 16-bit table reads 19.98)."""
    return min(ExtractOptions().min_contrast, 0.5 * abs(sc.circle_level - sc.plate_level))


def _make_probe(img, target, polarity, estimator, min_contrast=None):
    opts = ExtractOptions(estimator=estimator, polarity=polarity)
    if min_contrast is not None:
        opts = replace(opts, min_contrast=float(min_contrast))
    feats = extract(img, opts)
    idn = identify(feats, target, image_size=(img.shape[1], img.shape[0]))
    if not idn or len(idn.ids) < 4:
        raise RecordingError(f"the baseline's render of the scene holds {0 if not idn else len(idn.ids)} "
                             f"identified circles (need 4) for the signal-stage pixel model")
    lv = gray_levels(img, polarity=polarity)
    ids = np.asarray(idn.ids)
    rad = np.sqrt(feats.area[np.asarray(idn.feature_index)] / math.pi)
    return _PixelProbe(img.shape, np.asarray(idn.image_xy), rad, (float(lv.background), float(lv.foreground)),
                       polarity, ids=ids)


class SignalModel:
    """Pixel statistics and centroid motion of the signal-stage effects for one recording.

    Parameters
    ----------
    rec : Observations of the recording
    baseline : Baseline
    wave : WaveEstimate or None
    seed : int, seed of the renders (common random numbers across candidates)
    """

    def __init__(self, rec: Observations, baseline, wave: WaveEstimate | None, seed: int = 4242):
        self.rec, self.baseline, self.wave, self.seed = rec, baseline, wave, int(seed)
        ok = np.isfinite(rec.pix["noise_plate"])
        self.pair_frames = np.flatnonzero(ok & (np.arange(rec.n_frames) >= 1))
        self._probe = None
        self._ref: dict = {}
        self._memo: dict = {}
        self._table: dict = {}
        self.timing = VideoTiming()
        self.polarity = baseline.scene.target.polarity

    # -- rendering ------------------------------------------------------------------------
    def _scene(self) -> Scene:
        return self.baseline.scene

    def _gray(self, var_coh: float, pulse_gray: float = 0.0) -> GrayNoise:
        """The baseline's gray noise less the part the wave put into its measurement:
        ``var_coh`` at each level, times the fraction of that level's pixels whose pulse
        (``pulse_gray`` high) stays under full scale (:func:`_unclipped`): circles at 255 clip
        the pulse away, and their measured noise holds little of it."""
        g = self.baseline.gray_noise
        if var_coh <= 0:
            return g
        sc = self._scene()
        sp = float(g.sigma_at(sc.plate_level))
        sc_ = float(g.sigma_at(sc.circle_level))
        sp2 = math.sqrt(max(sp * sp - var_coh * _unclipped(sc.plate_level, sp, pulse_gray), 0.0))
        sc2 = math.sqrt(max(sc_ * sc_ - var_coh * _unclipped(sc.circle_level, sc_, pulse_gray), 0.0))
        d = sc.circle_level - sc.plate_level
        slope = (sc2 - sp2) / d if abs(d) > 1 else 0.0
        return GrayNoise(sigma_gray=sp2, slope_per_gray=slope, reference_gray=float(np.clip(sc.plate_level, 0, 255)))

    def _render(self, effects, gray: GrayNoise | None, n: int):
        fx = ([gray] if gray is not None and (gray.sigma_gray > 0 or gray.slope_per_gray) else []) + list(effects)
        if not any(e.stage == "signal" for e in fx):
            fx.append(Gain())
        return [f.image for f in Simulator(self._scene(), fx, seed=self.seed).run(n)]

    def probe(self):
        if self._probe is None:
            img = self._render([], self.baseline.gray_noise, 1)[0]
            self._probe = _make_probe(img, self._scene().target, self.polarity, self.baseline.estimator,
                                      min_contrast=_scene_gate(self._scene()))
        return self._probe

    def _pairs(self, sel) -> np.ndarray:
        fr = self.pair_frames
        inb = np.zeros(fr.size, bool)
        for a, b in sel.blocks:
            inb |= (fr >= a + 1) & (fr < b)
        fr = fr[inb]
        if fr.size > PAIRS:
            fr = fr[np.linspace(0, fr.size - 1, PAIRS).round().astype(int)]
        return fr

    def var_coh(self, params: dict) -> float:
        """Per-pixel temporal variance (gray^2) the wave adds over the noise-measurement frames."""
        w = self.wave
        pr = self.rec.plate_rows
        if w is None or pr is None:
            return 0.0
        key = ("var", round(float(params["frequency_hz"]), 3), round(float(params["duty"]), 5))
        if key not in self._table:
            W, H = self.rec.image_size
            pt = self.timing.pixel_times(H, W)[pr["rows"]][pr["mask"]]
            n = min(self.rec.noise.n_frames if self.rec.noise else 100, self.rec.n_frames)
            u = np.mod(float(params["frequency_hz"]) * pt[None, ::7] + w.phases[:n, None], 1.0)
            self._table[key] = float((u < float(params["duty"])).astype(np.float64).var(0).mean())
        a = float(volts_to_gray(params["amplitude_mv"] * 1e-3))
        return a * a * self._table[key]

    def _effects(self, sig, phases):
        out, var, pulse = [], 0.0, 0.0
        for name, p in sig:
            if name == "lowpass":
                out.append(Lowpass(cutoff_hz=float(p["cutoff_hz"])))
            elif name == "coherent_noise":
                out.append(PhasedCoherentNoise(amplitude_mv=float(p["amplitude_mv"]),
                                               frequency_hz=float(p["frequency_hz"]), duty=float(p["duty"]),
                                               frame_phases=tuple(float(x) for x in phases), fps=self._scene().fps))
                var = self.var_coh(p)
                pulse = float(volts_to_gray(float(p["amplitude_mv"]) * 1e-3))
        return out, var, pulse

    def _stats(self, imgs, feat_ids):
        pb = self.probe()
        col = np.array([np.flatnonzero(pb.edge_ids == i)[0] if np.any(pb.edge_ids == i) else -1 for i in feat_ids])
        col = col[col >= 0]
        rows = []
        for k in range(0, len(imgs), 2):
            d = pb.frame(imgs[k + 1], imgs[k])
            if "fuzz_h" in d and col.size:
                d["edge_ratio"] = float(d["fuzz_h"][col].sum() / max(d["fuzz_v"][col].sum(), 1e-12))
            rows.append(d)
        out = {}
        for k in ("plate_level", "circle_level", "noise_plate", "noise_circle", "line_coherence", "hcorr",
                  "edge_ratio"):
            v = np.array([r.get(k, np.nan) for r in rows], dtype=np.float64)
            v = v[np.isfinite(v)]
            if v.size:
                out[k] = float(v.mean())
        return out

    def pixel_delta(self, sig, sel) -> dict:
        """Change of the pixel statistics of selection ``sel`` by signal effects ``sig``
        ([(name, params)]), in the signature's units (log for std-like statistics)."""
        key = (sel.name, tuple((n, tuple(sorted((k, v) for k, v in p.items() if not isinstance(v, (list, dict)))))
                               for n, p in sig))
        if key in self._memo:
            return self._memo[key]
        fr = self._pairs(sel)
        if fr.size == 0:
            return {}
        phases = np.zeros(2 * fr.size)
        if self.wave is not None:
            phases[0::2] = self.wave.phases[fr - 1]
            phases[1::2] = self.wave.phases[fr]
        feat_ids = self.rec.ids[np.asarray(sel.features)]
        if sel.name not in self._ref:
            self._ref[sel.name] = self._stats(self._render([], self.baseline.gray_noise, 2 * fr.size), feat_ids)
        ref = self._ref[sel.name]
        eff, var, pulse = self._effects(sig, phases)
        got = self._stats(self._render(eff, self._gray(var, pulse), 2 * fr.size), feat_ids)
        out = {}
        gs = float(self.rec.gray_scale)
        for k, v in got.items():
            # the baseline's plate and circle levels are the recording's, measured with the
            # effect in it: a wave's mean (duty x pulse: 0.17 gray for 10 mV at 10 %) is in them
            # already, and adding it again is 120 standard errors of a 16-bit level
            if k in ref and k not in LEVEL_STATS:
                out[k] = (flog(k, v, gs) - flog(k, ref[k], gs)) if stat_info(k).log else v - ref[k]
        if len(self._memo) > 64:
            self._memo.clear()
        self._memo[key] = out
        return out

    # -- centroids under coherent interference -----------------------------------------------
    def _disp_table(self, f: float, duty: float):
        key = (round(f, 3), round(duty, 5))
        if key in self._table:
            return self._table[key]
        ph = self.wave.phases
        q = np.round(ph * 512).astype(int) % 512
        uq, inv = np.unique(q, return_inverse=True)
        if uq.size > 256:
            q = np.round(ph * 256).astype(int) % 256 * 2
            uq, inv = np.unique(q, return_inverse=True)
        # 16-bit output: noise-free 8-bit rounding would make the response to a pulse of a
        # fraction of a gray level a staircase, where the recording's noise dithers it
        sc = replace(self._scene(), dtype=np.uint16)
        eff = PhasedCoherentNoise(amplitude_mv=A_REF_MV, frequency_hz=f, duty=duty,
                                  frame_phases=tuple(float(x) for x in uq / 512.0), fps=sc.fps)
        tgt = sc.target
        fx = Simulator(sc, [eff], seed=self.seed)
        # the recording passed the extraction's contrast gate at its own levels; these renders
        # of those levels must too (a 20-level scene read from a 16-bit histogram is 19.98)
        mc = _scene_gate(sc)
        o1 = measure(((k / sc.fps, fr.image) for k, fr in enumerate(fx.run(uq.size))), tgt,
                     estimator=self.baseline.estimator, keep_rows=False, min_contrast=mc)
        o0 = measure(((k / sc.fps, fr.image) for k, fr in enumerate(Simulator(sc, [Gain()], seed=self.seed).run(3))),
                     tgt, estimator=self.baseline.estimator, keep_rows=False, min_contrast=mc)
        rid = self.rec.ids
        N = rid.size
        D = np.zeros((uq.size, N, 2))
        dA = np.zeros((uq.size, N))
        for j, i in enumerate(rid):
            a = np.flatnonzero(o1.ids == i)
            b = np.flatnonzero(o0.ids == i)
            if a.size and b.size:
                D[:, j] = o1.xy[:, a[0]] - o0.xy[0, b[0]]
                dA[:, j] = o1.area[:, a[0]] - o0.area[0, b[0]]
        D = np.nan_to_num(D)
        dA = np.nan_to_num(dA)
        self._table[key] = (D[inv], dA[inv])
        return self._table[key]

    def centroid_of(self, sig):
        """The centroid and area motion of the signal effects ``sig`` ([(name, params)]) as
        :meth:`centroid` gives it, or None when none of them moves centroids (only the
        coherent wave's sync and picture parts do; a cable's delay is absorbed by the pose)."""
        coh = next((p for n, p in sig if n == CoherentNoise.name), None)
        return self.centroid(coh) if coh is not None else None

    def centroid(self, params: dict):
        """(disp (F, N, 2) px, area change (F, N) px^2, noise scale) of ``coherent_noise``."""
        D, dA = self._disp_table(float(params["frequency_hz"]), float(params["duty"]))
        s = float(params["amplitude_mv"]) / A_REF_MV
        g = self.baseline.gray_noise
        sp = float(g.sigma_at(self._scene().plate_level))
        var = self.var_coh(params)
        q = 1.0 / 12.0 / float(self.rec.gray_scale) ** 2        # the rounding's variance, 8-bit gray^2
        scale = math.sqrt(max(sp * sp - var, 0.0) + q) / math.sqrt(sp * sp + q)
        return s * D, s * dA, scale
