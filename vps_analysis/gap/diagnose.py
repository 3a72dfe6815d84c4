"""Sim-to-real gap diagnosis: where the baseline fails, which effect explains it, held out.

The gap (fixed)
---------------
For a selection of the data (time blocks x features) and a model, every statistic ``s``
of :mod:`vps_analysis.gap.signature` gives ``z_s = (recording_s - model_s) / u_s`` where
``model_s`` is the mean over R independent replicas of the model (baseline simulations,
plus the effect's displacement for a fitted effect) and the uncertainty is

    u_s^2 = max(var_replicas_s, var_bootstrap_s) * (1 + 1/R) + u0_s^2

``var_replicas`` is the spread of the statistic over the baseline replicas (a recording of
this length, frame count, rate and estimator), ``var_bootstrap`` the recording's own
sampling error by a moving-block bootstrap within each time block, ``u0`` a small
allowance for the proxy's approximation (0.03 in log for std-like statistics, 0.02 for
correlations, 0.3 gray for levels). The uncertainty is fixed per selection, the same before
and after a fit, so the gap cannot shrink by inflating it. The gap is the mean of ``z^2``
over the statistics; the floor is the same scalar of each baseline replica against the
mean of the others (leave-one-out), averaged; ``floor_hi`` (the largest leave-one-out
value times 2) is the level below which a recording counts as explained.

Which effect
------------
Each centroid-moving catalogue effect whose statistics stand out of the baseline
(``EFFECT_STATS``, |z| > 3; the others are reported as showing no sign) is fitted (direct
estimate from the recording's common mode, then Nelder-Mead on the gap of its fit selection
through the proxies of :mod:`vps_analysis.gap.proxy`, common random numbers) and ranked by
how much it lowers the gap. Greedy forward selection adds the best effect while the gap is
above ``floor_hi`` and the effect removes at least 30 % of the excess over the floor and
lowers its own held-out gap; when the round's best does not, the effects already chosen are
refitted given each of the round's two best newcomers (a correlated vibration chosen first
may have soaked up a wobble) and the combination is judged. ``vibration`` is fitted as a
white part plus a correlated (Ornstein-Uhlenbeck) part (``white_fraction`` of the variance):
a chain can have both. A periodic common mode is fitted both as ``sync_wobble`` (x and y
amplitudes) and as ``slow_drift`` (horizontal only); on a sinusoid in x they fit alike, so
physics names it, not the ranking (``_periodic_choice``): periods below 15 s are a sync
wobble, above 30 s a drift, and between them a component in y makes a wobble and a waveform
with a 3rd harmonic stronger than the 2nd (a triangle) a drift.

The signal-stage effects (:mod:`vps_analysis.gap.signal`) are candidates when a pixel
statistic they move stands out of the baseline (z > 3): ``lowpass`` when the edges are wider
along the lines than across (``edge_ratio``; its cut-off fitted by a bounded 1-D search,
each step rendering a few frame pairs through the simulator), ``coherent_noise`` when the
noise is coherent along the lines (``line_coherence`` or ``hcorr``) and a wave is found on
the plate (frequency, duty and each frame's phase read from the images; the amplitude
fitted, moving the pixel statistics and, through a simulator-rendered table, the centroids
and areas). A periodic common mode at the found wave's frame alias is the wave's own: the
periodic models do not search those periods (and a fit landing there is not used). ``gain`` stays not identifiable (the
baseline uses the measured levels).

Verdict
-------
One of ``explained``, ``partly explained``, ``no gap``, ``unexplained``, ``cannot tell``
(:mod:`vps_analysis.gap.verdict`): ``cannot tell`` when the recording is too short for what
it shows (``_cannot_tell``: a periodic common mode needs two cycles in each time block; a
random motion's correlation time must be under a tenth of a block; a static residual
pattern needs >= 6 features of each colour of the spatial split), with the length that
would do.

Held out
--------
Temporal effects with periods or correlation times well below the block length
(``line_jitter``, ``sync_wobble``, ``vibration``): fitted on even time blocks, tested on odd
ones (4 blocks from 60 s of recording, else 2). Spatial, one-off and long-period effects
(``lens_distortion``; ``dropout``, one event; ``slow_drift``, whose period is comparable to
the recording, so no time block is much longer than it): fitted on one colour of a
checkerboard of features, tested on the other (the effect is shared by every feature, so
this tests that the fitted model, not the features' own noise, carries it). ``lowpass``
also by features: the cut-off is a constant of the chain (time blocks would hold out nothing
but the frames' noise), and the held-out circles' edges sit at other sub-pixel phases, so
the edge ratio of the other colour tests the fitted filter. ``coherent_noise`` by time
blocks: its frequency, duty and amplitude come from the even blocks only; the held-out
blocks' frame phases are read from their own plate rows (a free-running wave's phase is a
nuisance of every frame, like its gray noise), so the held-out gap tests the amplitude and
waveform, i.e. the pixel statistics and the centroid and area motion they predict. The combined
model is tested on odd blocks x the other features, data no fit has seen.

References
----------
Seed paper sections 2-3; DESIGN.md (effect catalogue, confounders).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from vps_centroid.camera import CameraModel
from vps_centroid.target import Target

from .baseline import Baseline, simulate
from .measure import Observations
from .proxy import CENTROID_EFFECTS, Proxy
from .signal import SIGNAL_EFFECTS, WAVE_RANGE_HZ, SignalModel, estimate_wave, lowpass_minus3db_hz
from .signature import Selection, band_periods_s, blocks_of, signature, stat_info
from .verdict import decide, sentence

__all__ = ["GapSpace", "Diagnosis", "diagnose", "SPLITS"]

SPLITS = {"line_jitter": "time", "sync_wobble": "time", "slow_drift": "features", "vibration": "time",
          "dropout": "features", "lens_distortion": "features", "lowpass": "features", "coherent_noise": "time"}
SPLIT_TEXT = {"time": "alternating time blocks (even fit, odd held out)",
              "features": "interleaved features (checkerboard: one colour fit, the other held out)",
              "time+features": "odd time blocks x held-out features"}
#: the split in words where an effect's own is more specific than its selection's
EFFECT_SPLIT_TEXT = {
    "lowpass": "interleaved features (checkerboard: the edge widths of one colour's circles fit, the other's "
               "held out; the cut-off is a constant of the chain, so circles at other sub-pixel phases test it)",
    "coherent_noise": "alternating time blocks (even fit, odd held out; the wave's frequency, duty and amplitude "
                      "from the even blocks only, each frame's phase read from its own plate rows)",
}
#: effects whose displacement differs between features in the block means (the others move
#: every feature alike or average out over a block: a pose fit absorbs them)
STATIC_EFFECTS = ("lens_distortion",)
#: the two periodic common-mode models; both search the same periods (no cut between them)
PERIODIC = ("sync_wobble", "slow_drift")
N_BOOT = 16
#: explained when the gap is below this factor times the largest leave-one-out floor value
FLOOR_HI_FACTOR = 2.0
#: a step is a dropout only when its offset stands this many standard errors out of the noise
STEP_SIGNIFICANCE = 6.0
#: static residuals below this (px) are not resolved: the replicas' quantization-phase spread
#: and the recording's averaged noise live there, and no lens error that matters is smaller
SPATIAL_TOL_PX = 0.002


def _u0(name: str) -> float:
    if name in ("plate_level", "circle_level"):
        return 0.3
    if name in ("spatial_rms", "radial_coef"):
        return SPATIAL_TOL_PX
    return 0.03 if stat_info(name).log else 0.02


def _align(rep: Observations, ids) -> Observations:
    """Re-index a replica's features to ``ids`` (NaN where the replica lacks one)."""
    if np.array_equal(rep.ids, ids):
        return rep
    pos = {int(i): k for k, i in enumerate(rep.ids)}
    F = rep.n_frames
    xy = np.full((F, len(ids), 2), np.nan)
    ar = np.full((F, len(ids)), np.nan)
    ref = np.full((len(ids), 2), np.nan)
    rad = np.full(len(ids), np.nan)
    fz = None if rep.fuzz is None else {key: np.full((F, len(ids)), np.nan) for key in rep.fuzz}
    for j, i in enumerate(ids):
        k = pos.get(int(i))
        if k is not None:
            xy[:, j], ar[:, j], ref[j], rad[j] = rep.xy[:, k], rep.area[:, k], rep.ref_xy[k], rep.radius_px[k]
            if fz is not None:
                for key in fz:
                    fz[key][:, j] = rep.fuzz[key][:, k]
    return Observations(rep.t_s, xy, ar, np.asarray(ids), ref, rad, rep.pix, rep.image_size, rep.noise,
                        rep.moving, rep.estimator, rep.levels, fz, rep.plate_rows, rep.gray_scale)


class GapSpace:
    """Recording, replicas and uncertainties of one selection; evaluates the gap of a model."""

    def __init__(self, rec: Observations, reps, proxies, sel: Selection, camera: CameraModel,
                 target: Target, rng: np.random.Generator, signal: SignalModel | None = None):
        self.rec, self.reps, self.proxies, self.sel = rec, reps, proxies, sel
        self.signal = signal
        self.camera, self.target = camera, target
        self.rec_stats = signature(rec, sel, camera, target)
        self.rep_base = [signature(r, sel, camera, target) for r in reps]
        boots = []
        for _ in range(N_BOOT):
            def res(n):
                L = max(8, n // 10)
                starts = rng.integers(0, n - L + 1, size=int(math.ceil(n / L)))
                return np.concatenate([np.arange(s, s + L) for s in starts])[:n]
            boots.append(signature(rec, sel, camera, target, resample=res))
        names = [k for k in self.rec_stats if all(k in s and math.isfinite(s[k]) for s in self.rep_base)
                 and math.isfinite(self.rec_stats[k]) and all(k in b for b in boots)]
        self.names = names
        R = len(reps)
        rb = np.array([[s[k] for k in names] for s in self.rep_base])
        bb = np.array([[b[k] for k in names] for b in boots])
        var_rep = rb.var(0, ddof=1)
        var_boot = bb.var(0, ddof=1)
        u0 = np.array([_u0(k) for k in names])
        self.u = np.sqrt(np.maximum(var_rep, var_boot) * (1 + 1.0 / R) + u0 ** 2)
        self.rec_vec = np.array([self.rec_stats[k] for k in names])
        self.base_vec = rb.mean(0)
        self.rep_vecs = rb
        loo = []
        for k in range(R):
            others = np.delete(rb, k, axis=0).mean(0)
            loo.append(float(np.mean(((rb[k] - others) / self.u) ** 2)))
        self.floor_values = loo
        self.floor = float(np.mean(loo))
        self.floor_hi = float(max(loo) * FLOOR_HI_FACTOR)

    def model_vec(self, effects: list[tuple[str, dict]]) -> np.ndarray:
        if not effects:
            return self.base_vec
        sig = [(n, p) for n, p in effects if n in SIGNAL_EFFECTS]
        mot = [(n, p) for n, p in effects if n not in SIGNAL_EFFECTS]
        # signal-stage effects: pixel statistics through short renders of the simulator
        pdelta = self.signal.pixel_delta(sig, self.sel) if sig and self.signal is not None else {}
        coh = next((p for n, p in sig if n == "coherent_noise"), None)
        cd = self.signal.centroid(coh) if coh is not None and self.signal is not None else None
        vals = []
        for rep, px, base in zip(self.reps, self.proxies, self.rep_base):
            if mot or cd is not None:
                xy = rep.xy.copy()
                ar = None
                if cd is not None:
                    disp, darea, scale = cd
                    mu = np.nanmean(xy, 0)
                    xy = mu + scale * (xy - mu) + disp
                    am = np.nanmean(rep.area, 0)
                    ar = am + scale * (rep.area - am) + darea
                for name, params in mot:
                    xy += px.displacement(name, params)
                # the pixel-domain statistics (and, without coherent_noise, the area's std)
                # do not depend on xy: the replica's own (computed once) are exact
                # the spatial statistics move only with a static, per-feature displacement
                s = signature(rep, self.sel, self.camera, self.target, xy=xy, pixel=False, area=ar is not None,
                              area_arr=ar, spatial=any(n in STATIC_EFFECTS for n, _ in mot))
            else:
                s = {}
            vals.append([s.get(k, base.get(k, np.nan)) + pdelta.get(k, 0.0) for k in self.names])
        return np.nanmean(np.array(vals), 0)

    def z(self, model_vec) -> np.ndarray:
        return (self.rec_vec - model_vec) / self.u

    def gap(self, effects) -> float:
        z = self.z(self.model_vec(effects))
        z = np.where(np.isfinite(z), z, 10.0)
        return float(np.mean(z * z))


# -- direct estimates ---------------------------------------------------------------------
def _offsets(t):
    """(F, B) indicator columns of the contiguous time blocks in ``t`` (block means were removed)."""
    cut = np.flatnonzero(np.diff(t) > 1.5 * np.median(np.diff(t))) + 1 if t.size > 2 else np.array([], int)
    ids = np.zeros(t.size, int)
    for c in cut:
        ids[c:] += 1
    return np.eye(ids.max() + 1)[ids]


def _sine_fit(t, v, periods, blocks=None):
    """Best single sinusoid (least squares over a period grid, refined, with one offset per
    time block): (period, amp, phase)."""
    B = _offsets(t) if blocks is None else blocks

    def power(T):
        w = 2 * math.pi / T
        A = np.concatenate([np.stack([np.sin(w * t), np.cos(w * t)], 1), B], 1)
        c, *_ = np.linalg.lstsq(A, v, rcond=None)
        return -float(np.sum((v - A @ c) ** 2)), c          # (minus) residual sum of squares

    grid = periods
    pw = [power(T)[0] for T in grid]
    k = int(np.argmax(pw))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    r = optimize.minimize_scalar(lambda T: -power(T)[0], bounds=(lo, hi), method="bounded",
                                 options={"xatol": 1e-4 * grid[k]})
    T = float(r.x)
    _, c = power(T)
    return T, float(math.hypot(c[0], c[1])), float(math.atan2(c[1], c[0]))


def _amp_at(t, v, T, blocks=None):
    w = 2 * math.pi / T
    A = np.concatenate([np.stack([np.sin(w * t), np.cos(w * t)], 1), _offsets(t) if blocks is None else blocks], 1)
    c, *_ = np.linalg.lstsq(A, v, rcond=None)
    return float(math.hypot(c[0], c[1]))


def _interval(t, v, step):
    """The interval [start, end) maximising |mean inside - mean outside| * sqrt(weights)."""
    n = v.size
    c = np.concatenate([[0.0], np.cumsum(v)])
    grid = np.unique(np.concatenate([np.arange(0, n, step), [n]]))
    best = (0.0, 0, 0)
    tot = c[-1]
    for i in grid:
        j = grid[grid > i + 2 * step]
        if j.size == 0:
            continue
        k = j - i
        s_in = c[j] - c[i]
        m_in = s_in / k
        m_out = np.where(n - k > 0, (tot - s_in) / np.maximum(n - k, 1), 0.0)
        score = np.abs(m_in - m_out) * np.sqrt(k * (n - k) / n)
        a = int(np.argmax(score))
        if score[a] > best[0]:
            best = (float(score[a]), int(i), int(j[a]))
    _, i0, j0 = best
    # refine edges frame by frame
    for _ in range(2):
        for which in (0, 1):
            cand = range(max(0, (i0 if which == 0 else j0) - step), min(n, (i0 if which == 0 else j0) + step) + 1)
            sc = []
            for e in cand:
                i, j = (e, j0) if which == 0 else (i0, e)
                if j - i < 2 or j > n:
                    sc.append(-1)
                    continue
                k = j - i
                m_in = (c[j] - c[i]) / k
                m_out = (tot - (c[j] - c[i])) / max(n - k, 1)
                sc.append(abs(m_in - m_out) * math.sqrt(k * (n - k) / n))
            e = list(cand)[int(np.argmax(sc))]
            if which == 0:
                i0 = e
            else:
                j0 = e
    k = j0 - i0
    off = (c[j0] - c[i0]) / k - (tot - (c[j0] - c[i0])) / max(n - k, 1)
    return i0, j0, float(off)


# -- the diagnosis ------------------------------------------------------------------------
@dataclass
class EffectFit:
    name: str
    params: dict
    gap_before: float
    gap_after: float
    heldout_gap_before: float
    heldout_gap_after: float
    split: str
    selected: bool = False
    note: str = ""

    def to_dict(self) -> dict:
        return {"name": self.name, "params": self.params, "gap_before": self.gap_before,
                "gap_after": self.gap_after, "heldout_gap_before": self.heldout_gap_before,
                "heldout_gap_after": self.heldout_gap_after, "split": EFFECT_SPLIT_TEXT.get(self.name,
                                                                                             SPLIT_TEXT[self.split]),
                "selected": self.selected, "note": self.note}


@dataclass
class Diagnosis:
    where: list
    effects: list
    diagnosis: list
    unexplained: bool
    floor: float
    gap: float
    gap_after: float
    heldout: dict
    not_identifiable: dict
    confounders: list
    remaining: list
    baseline: dict
    stats: dict = field(default_factory=dict)
    verdict: str = ""
    verdict_text: str = ""
    cannot_tell: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "verdict_text": self.verdict_text, "cannot_tell": self.cannot_tell,
                "where": self.where, "effects": [e.to_dict() for e in self.effects],
                "diagnosis": self.diagnosis, "unexplained": self.unexplained, "floor": self.floor,
                "gap": self.gap, "gap_after": self.gap_after, "heldout": self.heldout,
                "not_identifiable": self.not_identifiable, "confounders": self.confounders,
                "remaining": self.remaining, "baseline": self.baseline}


def _where(space: GapSpace, model_vec, fps, n_block, zmin=3.0):
    z = space.z(model_vec)
    out = []
    order = np.argsort(-np.abs(z))
    names = space.names
    bands = band_periods_s(n_block, fps)

    def band_text(ax):
        ks = [i for i, n in enumerate(names) if n.startswith(f"psd_{ax}_")]
        if not ks:
            return ""
        i = max(ks, key=lambda i: z[i])
        if z[i] < zmin:
            return ""
        b = int(names[i].split("_")[-1])
        lo, hi = bands[b]
        return f", concentrated at periods of {lo:.2g}-{hi:.2g} s"

    for i in order:
        if not abs(z[i]) >= zmin:
            break
        n = names[i]
        info = stat_info(n)
        if info.log:
            ratio = math.exp(space.rec_vec[i] - model_vec[i])
            words = f"{info.text}: {ratio:.2g}x the prediction"
            if n in ("std_x", "cm_std_x"):
                words += band_text("x")
            if n in ("std_y", "cm_std_y"):
                words += band_text("y")
            if n.startswith("psd_peak"):
                words = f"{n[-1]} common-mode spectral line (largest bin over median): {ratio:.2g}x the prediction"
            elif n.startswith("psd"):
                ax, b = n.split("_")[1], int(n.split("_")[2])
                lo, hi = bands[b]
                words = f"{ax} common-mode power at periods {lo:.2g}-{hi:.2g} s: {ratio:.2g}x the prediction"
            if n.startswith("adev"):
                ax, m = n.split("_")[1], int(n.split("_")[2])
                words = f"{ax} Allan deviation at {m / fps:.2g} s: {ratio:.2g}x the prediction"
        else:
            words = f"{info.text}: {space.rec_vec[i]:.3g} against {model_vec[i]:.3g} predicted"
            if n.startswith("acf"):
                ax, L = n.split("_")[1], int(n.split("_")[2])
                words = f"{ax} common-mode autocorrelation at lag {L}: {space.rec_vec[i]:.3g} against {model_vec[i]:.3g}"
        out.append({"statistic": n, "recording": float(np.exp(space.rec_vec[i]) if info.log else space.rec_vec[i]),
                    "baseline": float(np.exp(model_vec[i]) if info.log else model_vec[i]), "z": float(z[i]),
                    "stage": info.stage, "words": words})
    for ax in ("x", "y"):
        if f"std_{ax}" in names and not any(w["statistic"].endswith(f"_{ax}") or f"_{ax}_" in w["statistic"]
                                             for w in out):
            i = names.index(f"std_{ax}")
            out.append({"statistic": f"std_{ax}", "recording": float(np.exp(space.rec_vec[i])),
                        "baseline": float(np.exp(model_vec[i])), "z": float(z[i]), "stage": "",
                        "words": f"{ax} as predicted"})
    return out


class _Ctx:
    def __init__(self, rec, reps, proxies, camera, target, n_blocks, rng, progress, signal=None):
        F = rec.n_frames
        blocks = blocks_of(F, n_blocks)
        allf = tuple(range(len(rec.ids)))
        ids = rec.ids
        rows = ids // target.cols
        cols = ids % target.cols
        A = tuple(int(i) for i in np.flatnonzero((rows + cols) % 2 == 0))
        B = tuple(int(i) for i in np.flatnonzero((rows + cols) % 2 == 1))
        even, odd = tuple(blocks[0::2]), tuple(blocks[1::2])
        self.sel = {
            "all": Selection(tuple(blocks), allf, "all"),
            "time_fit": Selection(even, allf, "time_fit"), "time_held": Selection(odd, allf, "time_held"),
            "features_fit": Selection(tuple(blocks), A, "features_fit"),
            "features_held": Selection(tuple(blocks), B, "features_held"),
            "both_held": Selection(odd, B, "both_held"),
        }
        self.spaces = {}
        for k, s in self.sel.items():
            if progress:
                progress(f"signature {k}")
            self.spaces[k] = GapSpace(rec, reps, proxies, s, camera, target, rng, signal)
        self.rec, self.blocks, self.A = rec, blocks, A


def _cm(obs: Observations, sel: Selection, xy=None):
    """Common mode (F_sel, 2) and times of the selection's frames (block means removed)."""
    xy = obs.xy if xy is None else xy
    fe = np.asarray(sel.features)
    cms, ts, bid = [], [], []
    for k, (a, b) in enumerate(sel.blocks):
        r = xy[a:b][:, fe]
        r = np.nan_to_num(r - np.nanmean(r, 0))
        cms.append(r.mean(1))
        ts.append(obs.t_s[a:b])
        bid.append(np.full(b - a, k))
    bid = np.concatenate(bid)
    return np.concatenate(cms), np.concatenate(ts), np.eye(bid.max() + 1)[bid]


def _fit_effect(name, ctx: _Ctx, fixed, rec: Observations, fps, progress):
    """Fit one effect on its split's fit selection given the ``fixed`` effects."""
    split = SPLITS[name]
    sp_fit = ctx.spaces[f"{split}_fit"]
    T = rec.t_s[-1] + 1.0 / fps
    # residual common mode of the recording minus the mean model (for direct estimates)
    cm_rec, t, blk = _cm(rec, sp_fit.sel)
    cm_rec_all, t_all, _ = _cm(rec, ctx.sel["all"])
    note = ""
    x0, unpack = None, None

    def no_alias(periods):
        # a coherent wave's frame aliases are its own pattern: not searched by the periodic models
        w = getattr(ctx, "wave", None)
        if w is None:
            return periods
        keep = np.array([not _wave_alias(float(p), w.frequency_hz, fps) for p in periods])
        return periods[keep] if keep.sum() >= 10 else periods
    if name == "sync_wobble":
        periods = no_alias(np.geomspace(2.5 / fps, max(T / 2, 5.0 / fps), 400))
        Px, ax, _ = _sine_fit(t, cm_rec[:, 0], periods, blk)
        Py, ay, _ = _sine_fit(t, cm_rec[:, 1], periods, blk)
        P = Px if ax >= ay else Py
        ax, ay = _amp_at(t, cm_rec[:, 0], P, blk), _amp_at(t, cm_rec[:, 1], P, blk)
        x0 = np.log([max(ax, 1e-4), max(ay, 1e-4)])

        def unpack(v):
            return {"amplitude_x_px": float(math.exp(v[0])), "amplitude_y_px": float(math.exp(v[1])),
                    "period_s": float(P), "amplitude_kind": "peak"}
    elif name == "slow_drift":
        periods = no_alias(np.geomspace(2.5 / fps, 4 * T, 500))
        P, a, _ = _sine_fit(t, cm_rec[:, 0], periods, blk)
        x0 = np.log([max(a, 1e-4)])
        if P > T:
            note = (f"fitted period {P:.3g} s is longer than the recording ({T:.3g} s): a trend, not a "
                    f"visible periodic drift (warm-up drift or a longer period)")

        def unpack(v):
            return {"amplitude_px": float(math.exp(v[0])), "period_s": float(P), "amplitude_kind": "peak"}
    elif name == "dropout":
        step = max(2, int(round(0.5 * fps)))
        i0, j0, off = _interval(t_all, cm_rec_all[:, 1], step)
        start, dur = float(rec.t_s[i0]), float((j0 - i0) / fps)
        x0 = np.array([off])
        # the x common mode over the same interval: a dropout moves only y
        i0x, j0x, offx = _interval(t_all, cm_rec_all[:, 0], step)
        if abs(offx) > 0.5 * abs(off) and abs(i0x - i0) < 3 * step:
            note = "the step is in x as well as y: a camera sag or bump (confounder), not a TBC dropout"
        sig_cm = math.exp(ctx.spaces["all"].base_vec[ctx.spaces["all"].names.index("cm_std_y")])
        k_in = j0 - i0
        zstep = abs(off) * math.sqrt(k_in * (rec.n_frames - k_in) / rec.n_frames) / max(sig_cm, 1e-9)
        if zstep < STEP_SIGNIFICANCE:
            note = f"no significant step (offset {off:.3g} px is {zstep:.1f} standard errors)"
        elif j0 >= rec.n_frames - step or i0 <= step:
            note = ("the step does not come back within the recording: a shift (camera sag, bumped target) "
                    "rather than a dropout")

        def unpack(v):
            return {"offset_y_px": float(v[0]), "start_s": start, "duration_s": max(dur, 1.0 / fps)}
    elif name == "vibration":
        base_cm = np.exp(np.array([sp_fit.base_vec[sp_fit.names.index(k)] for k in ("cm_std_x", "cm_std_y")]))
        rec_cm = np.exp(np.array([sp_fit.rec_vec[sp_fit.names.index(k)] for k in ("cm_std_x", "cm_std_y")]))
        ex = np.sqrt(np.maximum(rec_cm ** 2 - base_cm ** 2, 1e-8))
        x0 = np.array([math.log(ex[0]), math.log(ex[1]), math.log(0.3), 0.0])

        def unpack(v):
            # two components (a chain can have both, as board_sync does): a white part and an
            # Ornstein-Uhlenbeck part of correlation time tau; white_fraction is the white
            # part's share of the variance (the same on both axes)
            wf = float(1.0 / (1.0 + math.exp(-v[3])))
            return {"sigma_x_px": float(math.exp(v[0])), "sigma_y_px": float(math.exp(v[1])),
                    "correlation_time_s": float(math.exp(v[2])), "white_fraction": wf}
    elif name == "line_jitter":
        i = sp_fit.names.index("dif_std_x")
        ex2 = math.exp(2 * sp_fit.rec_vec[i]) - math.exp(2 * sp_fit.base_vec[i])
        W = ctx.spaces["all"].proxies[0].W
        g = float(np.mean(np.sum(W * W, 0)))
        s0 = math.sqrt(max(ex2, 1e-8) / g)
        x0 = np.array([math.log(s0), -3.0])

        def unpack(v):
            s_, rho = float(math.exp(v[0])), float(0.98 / (1 + math.exp(-v[1])))
            # sigma and rho trade along a ridge at short correlation lengths; what a centroid
            # sees is the white-line equivalent sigma * sqrt((1 + rho) / (1 - rho))
            return {"sigma_px": s_, "line_correlation": rho,
                    "white_equivalent_sigma_px": s_ * math.sqrt((1 + rho) / (1 - rho))}
    elif name == "lens_distortion":
        def unpack(v):
            return {"k1": float(v[0])}
        x0 = np.array([0.0])
    elif name == "lowpass":
        def unpack(v):
            c = float(math.exp(v[0]))
            # cutoff_hz is the catalogue's parameter (cable_length_m its 5e8 / L rule); the
            # filter it gives at this pixel rate has its -3 dB point at minus3db_hz
            return {"cutoff_hz": c, "cable_length_m": 5.0e8 / c,
                    "minus3db_hz": lowpass_minus3db_hz(c, rec.image_size[0])}
        x0 = np.array([math.log(5e6)])
        note = ""
    elif name == "coherent_noise":
        w = ctx.wave
        f_w, d_w = float(w.frequency_hz), float(w.duty)
        x0 = np.array([math.log(max(w.amplitude_mv, 0.05))])
        note = (f"a wave along the lines: {f_w:.6g} Hz, duty {d_w:.3g}, pulse {w.amplitude_mv:.3g} mV read from the "
                f"plate (periodogram {w.snr:.0f}x its noise); fitted as the catalogue's square wave")
        if w.ramp_corr > 0.8:
            note += " (the folded pulse rises like a ramp: a sawtooth would fit it better)"

        def unpack(v):
            return {"amplitude_mv": float(math.exp(v[0])), "waveform": "square", "frequency_hz": f_w,
                    "duty": d_w}
    else:
        raise ValueError(name)

    def obj(v):
        return sp_fit.gap(fixed + [(name, unpack(v))])

    if progress:
        progress(f"fit {name}")
    if name == "lens_distortion":
        r = optimize.minimize_scalar(lambda k: obj([k]), bounds=(-0.6, 0.6), method="bounded",
                                     options={"xatol": 1e-3, "maxiter": 40})
        v = np.array([r.x])
    elif name == "lowpass":
        # -3 dB between 0.2 MHz (far below any video bandwidth) and 60 MHz (no visible effect)
        r = optimize.minimize_scalar(lambda c: obj([c]), bounds=(math.log(2e5), math.log(6e7)), method="bounded",
                                     options={"xatol": 0.02, "maxiter": 22})
        v = np.array([r.x])
    elif name == "coherent_noise":
        r = optimize.minimize_scalar(lambda a: obj([a]), bounds=(x0[0] - math.log(4.0), x0[0] + math.log(4.0)),
                                     method="bounded", options={"xatol": 0.005, "maxiter": 25})
        v = np.array([r.x])
    elif name == "dropout":
        r = optimize.minimize_scalar(lambda o: obj([o]), bracket=(x0[0] * 0.8, x0[0] * 1.2) if x0[0] else None,
                                     options={"maxiter": 20}) if abs(x0[0]) > 0 else None
        v = np.array([r.x]) if r is not None and r.fun < obj(x0) else x0
    else:
        opts = {"maxfev": 30 * len(x0) + 20, "xatol": 0.02, "fatol": 0.01}
        if name == "vibration":
            # scipy's default first simplex moves a zero start by 0.00025: the white-fraction
            # logit (started at 0) would never leave 0.5; steps of 0.3 in log sigma / tau, 1.5
            # in the logit
            st = np.array([0.3, 0.3, 0.5, 1.5])
            opts["initial_simplex"] = np.vstack([x0] + [x0 + np.eye(len(x0))[i] * st[i] for i in range(len(x0))])
        r = optimize.minimize(obj, x0, method="Nelder-Mead", options=opts)
        v = r.x
    params = unpack(v)
    return params, note


#: a periodic common mode this close (relative) to a wave's frame alias is the wave's own
ALIAS_TOL = 0.02


def _wave_alias(period_s: float, f_wave: float, fps: float) -> str:
    """A note when ``period_s`` is the frame alias of a coherent wave (its k-th harmonic,
    k = 1..3): the wave's pattern on the centroids repeats at ``frac(k f / fps)`` cycles per
    frame, so a periodic component there is the interference's, not a sync wobble or drift."""
    for k in (1, 2, 3):
        a = math.modf(k * f_wave / fps)[0]
        fa = min(a, 1.0 - a) * fps
        if fa > 0 and abs(1.0 / period_s - fa) <= ALIAS_TOL * fa:
            return (f"period {period_s:.4g} s is the frame alias of the wave found along the lines "
                    f"({f_wave:.6g} Hz{'' if k == 1 else f', harmonic {k}'} sampled at {fps:.4g} frames/s: "
                    f"{fa:.4g} Hz): the interference's own pattern rather than a sync wobble or drift")
    return ""


def _reduction(e: EffectFit, ctx: _Ctx) -> float:
    """Fraction of the held-out excess over the floor that effect fit ``e`` removes."""
    fl = ctx.spaces[f"{SPLITS[e.name]}_held"].floor
    return (e.heldout_gap_before - e.heldout_gap_after) / max(e.heldout_gap_before - fl, 1e-12)


#: the catalogue's periods: a sync wobble is a beat of the sync loop, seconds (the paper: 5 s
#: camera sync, 10 s external sync); a slow drift is the VCR/TBC's, minutes (10,000 frames)
WOBBLE_MAX_S = 30.0
DRIFT_MIN_S = 15.0
#: a harmonic counts when it is this many standard errors out and this fraction of the fundamental
HARMONIC_Z = 4.0
HARMONIC_FRACTION = 0.04


def _harmonics(ctx, period_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Amplitudes of harmonics 1-3 of the common mode at ``period_s``: (x (3,), y (3,), se)."""
    cm, t, blk = _cm(ctx.rec, ctx.sel["all"])
    w = 2 * math.pi / period_s
    cols = [f(k * w * t) for k in (1, 2, 3) for f in (np.sin, np.cos)]
    A = np.concatenate([np.stack(cols, 1), blk], 1)
    amps = []
    for ax in (0, 1):
        c, *_ = np.linalg.lstsq(A, cm[:, ax], rcond=None)
        amps.append(np.hypot(c[0:6:2], c[1:6:2]))
    # standard error of one amplitude: the baseline's common-mode std (white) over sqrt(n / 2)
    s_all = ctx.spaces["all"]
    sig = max(math.exp(s_all.base_vec[s_all.names.index(k)]) for k in ("cm_std_x", "cm_std_y"))
    return amps[0], amps[1], sig * math.sqrt(2.0 / max(t.size, 1))


def _periodic_choice(best: EffectFit, usable: list, ctx: _Ctx) -> EffectFit:
    """Name a periodic common-mode component: ``sync_wobble`` or ``slow_drift``, by physics.

    Both models are fitted over overlapping periods (each on its own split), and on a
    sinusoid in x they fit alike, so the ranking cannot decide. What does:

    - period: below ``DRIFT_MIN_S`` it is a sync wobble (seconds), above ``WOBBLE_MAX_S`` a
      drift (minutes);
    - axes: a drift is horizontal only; a component in y (significant, and >= 30 % of x) is
      a wobble;
    - waveform: a wobble is a sinusoid (a harmonic of it, e.g. the 2nd, is allowed); a drift
      of a tape transport is not one: a 3rd harmonic stronger than the 2nd (a triangle has
      1/9) makes it a drift.

    Between the two period limits with neither sign, the period decides against the geometric
    midpoint of the two limits.
    """
    other = next((e for e in usable if e.name in PERIODIC and e.name != best.name), None)
    if other is None:
        return best
    w, d = (best, other) if best.name == "sync_wobble" else (other, best)
    P = float(best.params["period_s"])
    if P < DRIFT_MIN_S:
        return w
    hx, hy, se = _harmonics(ctx, P)
    if hy[0] > HARMONIC_Z * se and hy[0] >= 0.3 * hx[0]:
        return w
    if P > WOBBLE_MAX_S:
        return d
    if hx[2] > HARMONIC_Z * se and hx[2] >= HARMONIC_FRACTION * hx[0] and hx[2] > hx[1]:
        return d
    return w if P < math.sqrt(DRIFT_MIN_S * WOBBLE_MAX_S) else d


#: the statistics (name prefixes) each centroid-moving effect moves: it is fitted only when
#: one of them stands out of the baseline by more than SCREEN_Z
EFFECT_STATS = {
    "line_jitter": ("dif_std_x", "corr_shared_x", "corr_apart_x", "std_x", "std_area"),
    "sync_wobble": ("cm_std", "adev", "acf", "psd", "std_x", "std_y"),
    "slow_drift": ("cm_std_x", "adev_x", "acf_x", "psd_x", "std_x", "step_x"),
    "dropout": ("step_y", "cm_std_y", "adev_y", "psd_y", "std_y"),
    "vibration": ("cm_std", "adev", "acf", "psd", "std_x", "std_y"),
    "lens_distortion": ("spatial_rms", "radial_coef"),
}
SCREEN_Z = 3.0
#: cycles of a period each time block must hold for a periodic model to be told from slow
#: random motion (a block whose mean is removed keeps less than a cycle of a longer period)
CYCLES_PER_BLOCK = 2.0
#: a random motion's correlation time may be at most this fraction of a block: slower, and it
#: is as much a period of a block's length as a random motion
TAU_PER_BLOCK = 0.1


def _cannot_tell(chosen, effects, ctx, fps, n_blocks, zs, candidates, above_floor) -> list:
    """What this recording is too short (or has too few features) to tell apart.

    Each item: ``effects`` (the candidates it cannot tell apart), ``reason`` (words),
    ``frames_needed`` / ``seconds_needed`` (the length that would do, NaN when no length
    would: features). Rules (physics of the catalogue's models, not the fit's ranking): a
    periodic common mode needs ``CYCLES_PER_BLOCK`` cycles in each time block to be a period
    rather than slow random motion; a random motion's correlation time must be well inside
    a block; a static residual pattern needs enough features for the spatial split.
    """
    out = []
    blk_s = ctx.sel["all"].block_len / fps
    T = ctx.rec.n_frames / fps

    def need(seconds):
        s_ = float(max(seconds, T))
        return {"frames_needed": int(math.ceil(s_ * fps)), "seconds_needed": s_}
    for e in chosen:
        if e.name == "sync_wobble":
            P = float(e.params["period_s"])
            if P * CYCLES_PER_BLOCK > blk_s:
                out.append({"effects": ["sync_wobble", "vibration", "slow_drift"],
                            "reason": f"a whole-frame motion at periods near {P:.3g} s, longer than half of this "
                                      f"recording's {blk_s:.3g} s time blocks: a sync wobble, slow random "
                                      f"vibration and a drift look alike here",
                            **need(n_blocks * CYCLES_PER_BLOCK * P * 1.1)})
        elif e.name == "vibration":
            tau = float(e.params["correlation_time_s"])
            if tau > TAU_PER_BLOCK * blk_s and 1.0 - float(e.params.get("white_fraction", 0.0)) > 0.2:
                out.append({"effects": ["vibration", "sync_wobble", "slow_drift"],
                            "reason": f"a slow whole-frame motion (correlation time {tau:.3g} s against "
                                      f"{blk_s:.3g} s time blocks): random vibration, a sync wobble of a "
                                      f"period this long and a drift look alike here",
                            # blocks long enough for tau, and for CYCLES_PER_BLOCK cycles of the
                            # period that looks alike (2 pi tau) or of a wobble fitted beside it
                            **need(n_blocks * 1.1 * max(tau / TAU_PER_BLOCK, CYCLES_PER_BLOCK * 2 * math.pi * tau,
                                                        *[CYCLES_PER_BLOCK * float(f.params["period_s"])
                                                          for f in effects if f.name == "sync_wobble"]))})
    few = len(ctx.A) < 6 or len(ctx.rec.ids) - len(ctx.A) < 6
    if above_floor and few and max(zs.get("spatial_rms", 0.0), abs(zs.get("radial_coef", 0.0))) > 3.0:
        out.append({"effects": ["lens_distortion"], "reason": "a static pattern in the mean positions, but too "
                    "few features for a held-out spatial split (>= 12 needed)", "frames_needed": float("nan"),
                    "seconds_needed": float("nan")})
    return out


def diagnose(rec: Observations, baseline: Baseline, camera: CameraModel, target: Target, *,
             replicas: int = 6, n_blocks: int | None = None, seed: int = 12345, progress=None,
             max_effects: int = 3) -> Diagnosis:
    """Diagnose the gap between a recording's observations and its baseline.

    Parameters
    ----------
    rec : Observations of the recording
    baseline : Baseline (from :func:`vps_analysis.gap.baseline.make_baseline`)
    camera, target : the CameraInfo model and the target
    replicas : int, independent baseline simulations (>= 3)
    n_blocks : int, time blocks (even: fit, odd: held out); default 4 for recordings of
        60 s or more, else 2 (blocks much longer than the periods the catalogue expects)
    seed : int, master seed of the replicas
    progress : callable(str), optional
    max_effects : int, most effects in a combination

    Returns
    -------
    Diagnosis
    """
    if n_blocks is None:
        n_blocks = 4 if rec.n_frames / rec.fps >= 60.0 else 2
    reps = []
    for k in range(replicas):
        if progress:
            progress(f"baseline replica {k + 1}/{replicas}")
        reps.append(_align(simulate(baseline, seed=seed + k), rec.ids))
    proxies = [Proxy(seed + k, r.t_s, r.ref_xy, r.radius_px, rec.image_size[1], camera, target, baseline.pose,
                     rec.ids) for k, r in enumerate(reps)]
    rng = np.random.default_rng(seed)
    signal = SignalModel(rec, baseline, None, seed=seed + 991)
    ctx = _Ctx(rec, reps, proxies, camera, target, n_blocks, rng, progress, signal)
    fps = rec.fps
    s_all = ctx.spaces["all"]
    not_ident = {
        "gray_noise": "measured from the images (section 3.2.1) and part of the baseline, not fitted",
        "gain": "not identifiable: the baseline uses the measured plate and circle levels, and a gain only "
                "rescales them; it would need the camera's nominal levels",
    }
    zs = dict(zip(s_all.names, s_all.z(s_all.base_vec)))
    # screening: an effect is fitted only when a statistic it moves stands out of the
    # baseline (|z| > SCREEN_Z); the others are reported as showing no sign
    candidates = []
    for name in CENTROID_EFFECTS:
        zmax = max((abs(v) for k, v in zs.items() if k.startswith(EFFECT_STATS[name])), default=0.0)
        if zmax > SCREEN_Z:
            candidates.append(name)
        else:
            not_ident[name] = (f"not fitted: no sign in this recording (the statistics it moves are as predicted, "
                               f"largest |z| = {zmax:.1f})")

    def zt(k):
        return f"{k} z = {zs[k]:.1f}" if k in zs else f"{k} not measured"
    # signal-stage effects: fitted when a pixel statistic they move stands out (z > 3)
    if zs.get("edge_ratio", 0.0) > 3.0:
        candidates.append("lowpass")
    else:
        not_ident["lowpass"] = (f"not fitted: no sign in this recording (edges along lines as wide as predicted, "
                                f"{zt('edge_ratio')}); a cable low-pass shows only in the edge width along x (its "
                                f"constant x delay is absorbed by the pose fit)")
    coh_z = max(zs.get("line_coherence", 0.0), zs.get("hcorr", 0.0))
    wave = None
    if coh_z > 3.0 and rec.plate_rows is not None:
        if progress:
            progress("coherent wave search")
        # frequency and waveform from the fit blocks of the time split only
        wave = estimate_wave(rec, fit_blocks=blocks_of(rec.n_frames, n_blocks)[0::2])
    signal.wave = ctx.wave = wave
    if wave is not None and coh_z > 3.0:
        candidates.append("coherent_noise")
    elif coh_z > 3.0:
        not_ident["coherent_noise"] = (f"interference along the lines ({zt('line_coherence')}, {zt('hcorr')}) but no "
                                       f"single frequency in {WAVE_RANGE_HZ[0]:.0f}-{WAVE_RANGE_HZ[1]:.0f} Hz: a swept "
                                       f"(sawtooth_sweep) or broadband interference, not fitted by this version")
    else:
        not_ident["coherent_noise"] = (f"not fitted: no sign in this recording (noise along the lines as "
                                       f"predicted: {zt('line_coherence')}, {zt('hcorr')})")
    if len(ctx.A) < 6 or len(rec.ids) - len(ctx.A) < 6:
        if "lens_distortion" in candidates:
            candidates.remove("lens_distortion")
        not_ident["lens_distortion"] = "not identifiable: too few features for a spatial split"
    gap0 = s_all.gap([])
    floor, floor_hi = s_all.floor, s_all.floor_hi
    selected: list[tuple[str, dict]] = []
    fits: dict[str, EffectFit] = {}
    chosen: list[EffectFit] = []
    confounders = []
    cur = gap0

    def flagged(e):
        return bool(e.note) and ("confounder" in e.note or "rather than" in e.note or "trend" in e.note
                                 or "no significant" in e.note)

    def fit_eval(name, fixed, before):
        params, note = _fit_effect(name, ctx, fixed, rec, fps, progress)
        if name in PERIODIC and wave is not None:
            al = _wave_alias(params["period_s"], wave.frequency_hz, fps)
            if al:
                note = al
        held = ctx.spaces[f"{SPLITS[name]}_held"]
        return EffectFit(name, params, before, s_all.gap(fixed + [(name, params)]), held.gap(fixed),
                         held.gap(fixed + [(name, params)]), SPLITS[name], note=note)

    for rnd in range(max_effects):
        if cur <= floor_hi:
            break
        round_fits = []
        for name in candidates:
            if name in [n for n, _ in selected]:
                continue
            ef = fit_eval(name, selected, cur)
            round_fits.append(ef)
            if rnd == 0:
                fits[name] = ef
        if not round_fits:
            break
        round_fits.sort(key=lambda e: e.gap_after)
        if flagged(round_fits[0]) and "no significant" not in round_fits[0].note \
                and "frame alias" not in round_fits[0].note:
            confounders.append(f"{round_fits[0].name}: {round_fits[0].note}")
        usable = [e for e in round_fits if not flagged(e)]
        if not usable:
            break
        best = usable[0]
        if best.name in PERIODIC:
            best = _periodic_choice(best, usable, ctx)
        ok = (cur - best.gap_after >= 0.3 * (cur - floor) and best.heldout_gap_after < best.heldout_gap_before)
        if not ok and selected:
            # polish: an effect chosen first may have absorbed part of what a newcomer explains
            # (a correlated vibration soaking up a wobble); refit the chosen ones given each of
            # the round's two best newcomers and judge the combination
            for cand in [best] + [e for e in usable if e is not best][:1]:
                kept = [fit_eval(n, [x for x in selected if x[0] != n] + [(cand.name, cand.params)], cur)
                        for n, _ in selected]
                combo = [(e.name, e.params) for e in kept] + [(cand.name, cand.params)]
                g = s_all.gap(combo)
                held_c = ctx.spaces[f"{SPLITS[cand.name]}_held"]
                if cur - g >= 0.3 * (cur - floor) and held_c.gap(combo) < held_c.gap(selected):
                    for e_old, e_new in zip(chosen, kept):
                        e_old.selected = False
                        e_new.selected = True
                        fits[e_new.name] = e_new
                    chosen = kept
                    selected = [(e.name, e.params) for e in kept]
                    best = cand
                    best.gap_after = g
                    ok = True
                    break
        if not ok:
            break
        best.selected = True
        chosen.append(best)
        fits[best.name] = best
        selected.append((best.name, best.params))
        cur = best.gap_after
        # swap step: an effect chosen early may have absorbed what a later one explains better
        if len(selected) >= 2:
            for i in range(len(selected) - 1):
                others = selected[:i] + selected[i + 1:]
                trial = []
                for name in candidates:
                    if name in [n for n, _ in selected]:
                        continue
                    e = fit_eval(name, others, cur)
                    if not flagged(e):
                        trial.append(e)
                trial.sort(key=lambda e: e.gap_after)
                if trial and trial[0].gap_after < 0.8 * cur and trial[0].heldout_gap_after < trial[0].heldout_gap_before:
                    new = trial[0]
                    # polish the kept effects given the newcomer
                    kept = []
                    for k, (n, _) in enumerate(others):
                        rest = [x for j, x in enumerate(others) if j != k] + [(new.name, new.params)]
                        kept.append(fit_eval(n, rest, cur))
                    old = chosen[i]
                    old.selected = False
                    fits[old.name] = fits.get(old.name, old)
                    new.selected = True
                    chosen = [e for e in chosen if e.name != old.name]
                    chosen = [next((k2 for k2 in kept if k2.name == e.name), e) for e in chosen] + [new]
                    for e in chosen:
                        e.selected = True
                    selected = [(e.name, e.params) for e in chosen]
                    cur = s_all.gap(selected)
                    for e in chosen:
                        fits[e.name] = e
                    break
    effects = chosen + sorted([e for n, e in fits.items() if not e.selected], key=lambda e: e.gap_after)
    splits = {SPLITS[n] for n, _ in selected}
    if splits == {"time", "features"}:
        key, split_name = "both_held", "time+features"
    elif splits:
        key = f"{splits.pop()}_held"
        split_name = key.split("_")[0]
    else:
        key, split_name = "time_held", "time"
    held = ctx.spaces[key]
    hb, ha = held.gap([]), held.gap(selected)
    unexplained = bool(ha > held.floor_hi)
    remaining = _where(held, held.model_vec(selected), fps, held.sel.block_len) if unexplained else []
    remaining = [w for w in remaining if w["stage"]]
    remaining_z = remaining
    if unexplained and not confounders:
        if any(w["statistic"] in ("spatial_rms", "radial_coef") for w in remaining):
            confounders.append("static pattern of the mean residual not explained by lens_distortion k1: wrong "
                               "intrinsics, target-model error or an unmodelled lens (unexplained)")
    where = _where(s_all, s_all.base_vec, fps, ctx.sel["all"].block_len)
    cannot = _cannot_tell(chosen, effects, ctx, fps, n_blocks, zs, candidates, gap0 > floor_hi)
    verdict = decide(selected, hb, ha, held.floor_hi, cannot, heldout_floor=held.floor, remaining=remaining_z)
    unexplained = verdict in ("unexplained", "partly explained")
    text = sentence(verdict, [n for n, _ in selected], where=where, remaining=remaining, cannot=cannot)
    return Diagnosis(verdict=verdict, verdict_text=text, cannot_tell=cannot,
                     where=where, effects=effects, diagnosis=[n for n, _ in selected], unexplained=unexplained,
                     floor=floor, gap=gap0, gap_after=cur,
                     heldout={"split": SPLIT_TEXT[split_name], "gap_before": hb, "gap_after": ha,
                              "floor": held.floor, "floor_hi": held.floor_hi},
                     not_identifiable=not_ident, confounders=confounders, remaining=remaining,
                     baseline=baseline.describe(),
                     stats={"names": s_all.names, "recording": s_all.rec_vec.tolist(),
                            "baseline": s_all.base_vec.tolist(), "u": s_all.u.tolist(),
                            "after": s_all.model_vec(selected).tolist(), "floor_hi": floor_hi,
                            "floor_values": s_all.floor_values, "block_len": ctx.sel["all"].block_len})
