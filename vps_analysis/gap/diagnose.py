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
(its module's
``GAP.stats``, |z| > 3; the others are reported as showing no sign) is fitted (direct
estimate from the recording's common mode, then Nelder-Mead on the gap of its fit selection
through the proxies of :mod:`vps_analysis.gap.proxy`, common random numbers; ``FIT_REPLICAS``
can make the objective take the effect's change from fewer replicas, default all) and ranked by
how much it lowers the gap. Greedy forward selection adds the best effect while the gap is
above ``floor_hi`` and the effect removes at least 30 % of the excess over the floor and
lowers its own held-out gap; when the round's best does not, the effects already chosen are
refitted given each of the round's two best newcomers (a correlated vibration chosen first
may have soaked up a wobble) and the combination is judged. ``vibration`` is fitted as a
white part plus a correlated (Ornstein-Uhlenbeck) part (``white_fraction`` of the variance):
a chain can have both. A periodic common mode is fitted both as ``sync_wobble`` (x and y
amplitudes) and as ``slow_drift`` (horizontal only); on a sinusoid in x they fit alike, so
physics names it, not the ranking (``_periodic_choice``): periods below 15 s are a sync
wobble, above 30 s a drift, and between them a waveform in x with a 3rd harmonic stronger
than the 2nd (a triangle) a drift, else a sinusoidal component in y a wobble (a step in y is
not one); the harmonics are read after the other chosen effects are removed from the common
mode. A sync wobble must be a spectral
line (``_line_coherence``: its phase holds over the held-out segments; the strongest bin of a
band-limited vibration's does not). Any two candidates whose held-out gaps (odd blocks x
held-out features, data neither fit saw) differ by less than ``TIE_Z`` standard errors of the
difference tie (``_tie``): the physics decides when it can, else the verdict is ``cannot tell``
with both named and the length that would do.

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

from vps_centroid.blas import one_blas_thread
from vps_centroid.camera import CameraModel
from vps_centroid.sim.effects import REGISTRY, gap_model
from vps_centroid.target import Target

from .baseline import Baseline, simulate
from .measure import PIXEL_STATS, Observations
from .modes import decompose, mode_sentence
from .proxy import Proxy
from .signal import WAVE_RANGE_HZ, SignalModel, estimate_wave
from .signature import Selection, _spatial, band_periods_s, blocks_of, signature, stat_info
from .verdict import decide, sentence

__all__ = ["GapSpace", "Diagnosis", "diagnose", "SPLITS", "FitContext"]


def _gm(name: str):
    g = gap_model(name)
    if g is None or g.fit is None:
        raise ValueError(f"effect {name!r} has no gap fit")
    return g


def _split(name: str) -> str:
    """The held-out split of a fitted effect (its module's ``GAP.split``)."""
    return _gm(name).split


def _kind(name: str) -> str:
    g = gap_model(name)
    return g.kind if g is not None else "none"


#: effect -> held-out split of every effect the gap fits (as registered at import; the
#: diagnosis reads the registry itself)
SPLITS = {n: g.split for n, g in REGISTRY.items() if g is not None and g.fit is not None}
SPLIT_TEXT = {"time": "alternating time blocks (even fit, odd held out)",
              "features": "interleaved features (checkerboard: one colour fit, the other held out)",
              "time+features": "odd time blocks x held-out features"}
N_BOOT = 16
#: a residual mode is named in the verdict when it carries at least this share of the excess
MODE_SHARE_MIN = 0.5
#: explained when the gap is below this factor times the largest leave-one-out floor value
FLOOR_HI_FACTOR = 2.0
#: replicas whose change with an effect a fit's objective evaluates (of the diagnosis's R; the
#: uncertainties, the floor and every gap a decision reads use all R); None: all R. Each
#: evaluation costs a signature per replica (the fits were half of a diagnosis's time), but 3
#: moved board_sync's correlated vibration time (1.2 s in the preset) from 1.73 to 2.61 s at
#: 1,500 frames, past the cannot-tell rule's tenth of a block (2.5 s): its verdict went from
#: `explained` to `cannot tell` (the 14-case test set kept every verdict), so all are used
FIT_REPLICAS: int | None = None
#: static residuals below this (px) are not resolved: the replicas' quantization-phase spread
#: and the recording's averaged noise live there, and no lens error that matters is smaller
SPATIAL_TOL_PX = 0.002


def _u0(name: str, gray_scale: float = 1.0) -> float:
    if name in ("plate_level", "circle_level"):
        return 0.3 * gray_scale              # 0.3 gray (8-bit): a mono16 level is in 1/257 of one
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
        self._pix = {}            # pixel statistics of rendered replicas (GAP.pixel_proxy), by id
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
        u0 = np.array([_u0(k, float(rec.gray_scale)) for k in names])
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

    def model_vec(self, effects: list[tuple[str, dict]], n_reps: int | None = None) -> np.ndarray:
        """The model's statistics: the mean over the replicas of each replica with the effects
        added. ``n_reps`` (a fit's objective, ``FIT_REPLICAS``): the effects' change is taken
        from the first ``n_reps`` replicas only (common random numbers: each replica with and
        without the effects) and added to the mean of all of them, so a model without effects
        is the baseline itself and only the effect's share carries the smaller sample."""
        if not effects:
            return self.base_vec
        part = n_reps is not None and n_reps < len(self.reps)
        reps = self.reps[:n_reps] if part else self.reps
        sig = [(n, p) for n, p in effects if _kind(n) == "signal"]
        mot = [(n, p) for n, p in effects if _kind(n) != "signal"]
        # signal-stage effects: pixel statistics through short renders of the simulator
        pdelta = self.signal.pixel_delta(sig, self.sel) if sig and self.signal is not None else {}
        cd = self.signal.centroid_of(sig) if sig and self.signal is not None else None
        vals = []
        for rep, px, base in zip(reps, self.proxies, self.rep_base):
            if mot or cd is not None:
                xy = rep.xy           # the replica's own until the first displacement (no copy)
                ar = None
                if cd is not None:
                    disp, darea, scale = cd
                    mu = np.nanmean(xy, 0)
                    xy = mu + scale * (xy - mu) + disp
                    am = np.nanmean(rep.area, 0)
                    ar = am + scale * (rep.area - am) + darea
                pix_rep = None
                for name, params in mot:
                    d = px.displacement(name, params)
                    if xy is rep.xy:
                        xy = xy + d
                    else:
                        xy += d
                    # an effect that also changes the areas (its GAP.area_proxy: JPEG, a blur)
                    area_fn = _gm(name).area_proxy
                    if area_fn is not None:
                        da = area_fn(px, params)
                        if da is not None:
                            ar = (rep.area.copy() if ar is None else ar) + da
                    # a rendered replica's pixel statistics in place of the replica's (GAP.pixel_proxy)
                    pfn = _gm(name).pixel_proxy
                    pix_rep = (pfn(px, params) if pfn is not None else None) or pix_rep
                # the pixel-domain statistics (and, without coherent_noise, the area's std)
                # do not depend on xy: the replica's own (computed once) are exact
                # the spatial statistics move only with a static, per-feature displacement
                s = signature(rep, self.sel, self.camera, self.target, xy=xy, pixel=False, area=ar is not None,
                              area_arr=ar, spatial=any(_gm(n).static for n, _ in mot))
                if pix_rep is not None:
                    s.update(self._pix.get(id(pix_rep)) or self._pix.setdefault(id(pix_rep), {
                        k: v for k, v in signature(pix_rep, self.sel, self.camera, self.target, spatial=False).items()
                        if k in PIXEL_STATS}))
            else:
                s = {}
            vals.append([s.get(k, base.get(k, np.nan)) + pdelta.get(k, 0.0) for k in self.names])
        if part:
            return self.base_vec + np.nanmean(np.array(vals) - self.rep_vecs[:len(reps)], 0)
        return np.nanmean(np.array(vals), 0)

    def z(self, model_vec) -> np.ndarray:
        return (self.rec_vec - model_vec) / self.u

    def gap(self, effects, n_reps: int | None = None) -> float:
        z = self.z(self.model_vec(effects, n_reps))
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
                "heldout_gap_after": self.heldout_gap_after,
                "split": (gap_model(self.name).split_text if gap_model(self.name) is not None else "")
                or SPLIT_TEXT[self.split],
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
    residual_modes: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "verdict_text": self.verdict_text, "cannot_tell": self.cannot_tell,
                "where": self.where, "effects": [e.to_dict() for e in self.effects],
                "diagnosis": self.diagnosis, "unexplained": self.unexplained, "floor": self.floor,
                "gap": self.gap, "gap_after": self.gap_after, "heldout": self.heldout,
                "not_identifiable": self.not_identifiable, "confounders": self.confounders,
                "remaining": self.remaining, "baseline": self.baseline, "residual_modes": self.residual_modes}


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
        self.rec, self.blocks, self.A, self.progress = rec, blocks, A, progress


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


class FitContext:
    """What an effect module's ``GAP.fit``, ``GAP.screen`` and ``GAP.cannot_tell`` see of the
    diagnosis (:class:`vps_centroid.sim.effects.GapModel`).

    Attributes
    ----------
    fps, duration_s, n_frames, t_s, width : the recording's rate, length (s), frames, frame
        times (s) and image width (px)
    cm, t, blk : the recording's residual common mode (F_sel, 2) px of the effect's fit
        selection (block means removed), its times and block indicator columns
    cm_all, t_all, blk_all : the same over the whole recording; cm_whole: over the whole
        recording as one block (only its mean removed)
    features : the fit selection's feature indices (into the recording's features)
    proxies, replicas, baseline : the replicas' proxy helpers, their observations, the baseline
        (``simulate_replica(seed, effects)``: a replica again with effects added)
    wave : the coherent wave found along the lines (or None)
    line_gain : mean over features of the sum of squared scan-line weights (a white line
        jitter of sigma moves a weighted centroid by sigma * sqrt(line_gain))
    block_s, n_blocks : time-block length (s) and number
    cycles_per_block, tau_per_block : the cannot-tell rules' constants
    wobble_periods_s : periods of the fitted periodic effects in the role of a wobble
    wave_range_hz : frequencies searched for a coherent wave

    Methods: ``sine_fit(t, v, periods, blk)``, ``amp_at(t, v, period, blk)``,
    ``interval(t, v, step)`` (direct estimators), ``no_alias(periods)`` (a coherent wave's
    frame aliases removed), ``rec_stat(k)`` / ``base_stat(k)`` (statistic ``k`` of the
    recording / mean baseline on the fit selection, in the signature's units; ``base_stat_all``
    over everything), ``zt(k)`` (``"k z = ..."`` for texts), ``find_wave()``, ``log_se(name,
    params, key)`` (a chosen effect's parameter's standard error in log, for the cannot-tell
    rules; ``chosen``: the chosen effects).
    """

    cycles_per_block = None   # set below (module constants defined later)
    features = None
    tau_per_block = None
    wave_range_hz = WAVE_RANGE_HZ

    def __init__(self, ctx, rec: Observations, fps: float, split: str | None = None, zs=None, n_blocks=None,
                 fits=(), fixed=()):
        self._ctx, self.rec, self.fps = ctx, rec, fps
        self.duration_s = rec.t_s[-1] + 1.0 / fps
        self.n_frames, self.t_s = rec.n_frames, rec.t_s
        self.width = getattr(rec, "image_size", (0, 0))[0]
        self.zs = zs or {}
        self.n_blocks = n_blocks
        self.block_s = ctx.sel["all"].block_len / fps
        self.wobble_periods_s = [float(f.params["period_s"]) for f in fits if _role(f.name) == "wobble"]
        #: the chosen effects (name, params), for a cannot-tell rule's standard errors (:meth:`log_se`)
        self.chosen = [(f.name, f.params) for f in fits if getattr(f, "selected", False)]
        if split is not None:
            self._fit = ctx.spaces[f"{split}_fit"]
            # residual common mode of the recording (for direct estimates), less the common mode
            # of the fixed effects that are known time series (:func:`_known_cm`: a dropout's step
            # left in would read as a 25 s sync wobble in y)
            self.cm, self.t, self.blk = _cm(rec, self._fit.sel)
            self.cm_all, self.t_all, self.blk_all = _cm(rec, ctx.sel["all"])
            # and over the whole recording as one block (a one-off event's location: a step
            # filling most of a block lost most of itself with the block's mean)
            whole = Selection(((0, rec.n_frames),), ctx.sel["all"].features, "whole")
            self.cm_whole, _, _ = _cm(rec, whole)
            known = _known_cm(ctx, fixed, f"{split}_fit")
            if known is not None:
                self.cm = self.cm - known
                self.cm_all = self.cm_all - _known_cm(ctx, fixed, "all")
                self.cm_whole = self.cm_whole - _known_cm(ctx, fixed, whole)
            self.features = self._fit.sel.features
        self.cycles_per_block, self.tau_per_block = CYCLES_PER_BLOCK, TAU_PER_BLOCK
        self.screen_z = SCREEN_Z

    screen_z = None

    @property
    def camera(self) -> CameraModel:
        return self._ctx.spaces["all"].camera

    @property
    def target(self) -> Target:
        return self._ctx.spaces["all"].target

    @property
    def pose(self):
        """The baseline's pose (the target as the recording sees it)."""
        return self._ctx.baseline.pose

    def spatial_rms(self, xy, ids, target=None) -> float:
        """The ``spatial_rms`` statistic (residual after a pose fit, px) of mean positions
        ``xy`` (K, 2) of ``target``'s features ``ids`` (the recording's target by default)."""
        return _spatial(np.asarray(xy, dtype=np.float64), np.asarray(ids), self.camera,
                        self.target if target is None else target)[0]

    def u_all(self, k) -> float:
        """Standard error of statistic ``k`` over the whole recording (NaN when not measured)."""
        s_all = self._ctx.spaces["all"]
        return float(s_all.u[s_all.names.index(k)]) if k in s_all.names else float("nan")

    def log_se(self, name: str, params: dict, key: str, step: float = 0.3) -> float:
        """Standard error of ``log(params[key])`` of the chosen effect ``name`` from the
        curvature of its fit selection's gap (the other chosen effects fixed), taking the
        recording's own sampling noise as one unit of z per statistic (as :func:`_tie` does):
        with N statistics, N times the gap is a chi-square and its rise by 1 is one standard
        error, ``se = sqrt(2 / (N G''))``. The other parameters are held at their fitted
        values (a conditional standard error). NaN when the curvature is not positive."""
        sp = self._ctx.spaces.get(f"{_split(name)}_fit")
        if sp is None:
            return float("nan")
        fixed = [(n, p) for n, p in self.chosen if n != name]
        v0 = float(params[key])
        if not v0 > 0:
            return float("nan")
        g = [sp.gap(fixed + [(name, {**params, key: v0 * math.exp(k * step)})]) for k in (-1, 0, 1)]
        curv = (g[0] - 2 * g[1] + g[2]) / (step * step)
        if not curv > 0:
            return float("nan")
        return float(math.sqrt(2.0 / (len(sp.names) * curv)))

    sine_fit = staticmethod(lambda t, v, periods, blocks=None: _sine_fit(t, v, periods, blocks))
    amp_at = staticmethod(lambda t, v, T, blocks=None: _amp_at(t, v, T, blocks))
    interval = staticmethod(lambda t, v, step: _interval(t, v, step))

    @property
    def wave(self):
        return getattr(self._ctx, "wave", None)

    @property
    def replicas(self):
        """The baseline replicas' observations (aligned to the recording's features)."""
        return self._ctx.spaces["all"].reps

    @property
    def baseline(self):
        """The :class:`~vps_analysis.gap.baseline.Baseline` the replicas simulate."""
        return getattr(self._ctx, "baseline", None)

    def simulate_replica(self, seed: int, effects=(), n_frames: int | None = None,
                         phase_jitter: bool = True) -> Observations:
        """One baseline replica again with ``effects`` added (same seed: the same gray-noise
        draws; ``n_frames`` its first frames only; ``phase_jitter=False``: at the fitted pose,
        the recording's own sub-pixel phases), measured like the replicas and aligned to the
        recording's features."""
        return _align(simulate(self._ctx.baseline, seed=int(seed), effects=tuple(effects), n_frames=n_frames,
                               phase_jitter=phase_jitter), self.rec.ids)

    @property
    def proxies(self):
        """The replicas' proxy helpers (an effect's fit may leave measured inputs for its
        proxy in their ``shared`` dict)."""
        return self._ctx.spaces["all"].proxies

    @property
    def line_gain(self) -> float:
        W = self._ctx.spaces["all"].proxies[0].W
        return float(np.mean(np.sum(W * W, 0)))

    def rec_stat(self, k):
        return self._fit.rec_vec[self._fit.names.index(k)]

    def base_stat(self, k):
        return self._fit.base_vec[self._fit.names.index(k)]

    def base_stat_all(self, k):
        s_all = self._ctx.spaces["all"]
        return s_all.base_vec[s_all.names.index(k)]

    def no_alias(self, periods):
        # a coherent wave's frame aliases are its own pattern: not searched by the periodic models
        w = self.wave
        if w is None:
            return periods
        keep = np.array([not _wave_alias(float(p), w.frequency_hz, self.fps) for p in periods])
        return periods[keep] if keep.sum() >= 10 else periods

    def zt(self, k):
        return f"{k} z = {self.zs[k]:.1f}" if k in self.zs else f"{k} not measured"

    def find_wave(self):
        """Search the plate rows for a coherent wave (frequency and waveform from the fit blocks
        of the time split only); sets it for the diagnosis; None when none is found."""
        rec = self.rec
        if rec.plate_rows is None:
            return None
        if self._ctx.progress:
            self._ctx.progress("coherent wave search")
        self._ctx.wave = estimate_wave(rec, fit_blocks=blocks_of(rec.n_frames, self.n_blocks)[0::2])
        return self._ctx.wave


def _role(name: str) -> str:
    g = gap_model(name)
    return g.periodic if g is not None else ""


def _fit_effect(name, ctx: _Ctx, fixed, rec: Observations, fps, progress):
    """Fit one effect on its split's fit selection given the ``fixed`` effects: the effect
    module's ``GAP.fit`` gives the initial guess, bounds and free parameters."""
    gm = _gm(name)
    sp_fit = ctx.spaces[f"{gm.split}_fit"]
    plan = gm.fit(FitContext(ctx, rec, fps, gm.split, fixed=fixed))
    x0, unpack = np.asarray(plan.x0, dtype=np.float64), plan.unpack

    def obj(v):
        return sp_fit.gap(fixed + [(name, unpack(v))], FIT_REPLICAS)

    if progress:
        progress(f"fit {name}")
    if plan.method == "bounded":
        r = optimize.minimize_scalar(lambda k: obj([k]), bounds=plan.bounds, method="bounded", options=plan.options)
        v = np.array([r.x])
    elif plan.method == "bracket":
        r = optimize.minimize_scalar(lambda o: obj([o]), bracket=plan.bracket, options=plan.options)
        v = np.array([r.x]) if r.fun < obj(x0) else x0
    elif plan.method == "none":
        v = x0
    elif plan.method == "nelder-mead":
        opts = {"maxfev": 30 * len(x0) + 20, "xatol": 0.02, "fatol": 0.01}
        opts.update(plan.options)
        r = optimize.minimize(obj, x0, method="Nelder-Mead", options=opts)
        v = r.x
    else:
        raise ValueError(f"effect {name}: unknown fit method {plan.method!r}")
    return unpack(v), plan.note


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
    fl = ctx.spaces[f"{_split(e.name)}_held"].floor
    return (e.heldout_gap_before - e.heldout_gap_after) / max(e.heldout_gap_before - fl, 1e-12)


#: the catalogue's periods: a sync wobble is a beat of the sync loop, seconds (the paper: 5 s
#: camera sync, 10 s external sync); a slow drift is the VCR/TBC's, minutes (10,000 frames)
WOBBLE_MAX_S = 30.0
DRIFT_MIN_S = 15.0
#: a harmonic counts when it is this many standard errors out and this fraction of the fundamental
HARMONIC_Z = 4.0
HARMONIC_FRACTION = 0.04


def _fixed_cm(ctx, fixed, key: str = "all") -> np.ndarray:
    """Mean common mode (F_sel, 2) px the ``fixed`` effects add (over the replicas' proxies;
    block means removed), on the selection ``key`` (the whole recording by default)."""
    sel = ctx.sel[key] if isinstance(key, str) else key
    fe = np.asarray(sel.features)
    out = None
    sp = ctx.spaces["all"]
    for px in sp.proxies:
        d = sum(px.displacement(n, p) for n, p in fixed if _kind(n) != "signal")
        if isinstance(d, int):
            return None
        cms = []
        for a, b in sel.blocks:
            r = np.nan_to_num(d[a:b][:, fe] - np.nanmean(d[a:b][:, fe], 0))
            cms.append(r.mean(1))
        c = np.concatenate(cms)
        out = c if out is None else out + c
    return out / len(sp.reps)


def _known_cm(ctx, fixed, key: str):
    """The common mode (F_sel, 2) px of those ``fixed`` effects whose displacement is the same
    in every replica (a known time series: a dropout's step at its fitted start), on selection
    ``key``; None when there is none. An effect drawn afresh in each replica (a vibration, a
    wobble or drift of random phase) is a model of the statistics, not of this recording's
    time series: its replicas' mean is no estimate of what it put in the recording."""
    pxs = ctx.spaces["all"].proxies
    known = []
    for n, p in fixed:
        if _kind(n) == "signal":
            continue
        d0 = pxs[0].displacement(n, p)
        if all(np.array_equal(d0, px.displacement(n, p)) for px in pxs[1:3]):
            known.append((n, p))
    return _fixed_cm(ctx, known, key) if known else None


def _harmonics(ctx, period_s: float, fixed=()) -> tuple[np.ndarray, np.ndarray, float]:
    """Amplitudes of harmonics 1-3 of the common mode at ``period_s``: (x (3,), y (3,), se);
    the common mode of the ``fixed`` effects (the others already chosen: a dropout's step in
    y would otherwise read as a y component) is removed first."""
    cm, t, blk = _cm(ctx.rec, ctx.sel["all"])
    if fixed:
        fcm = _fixed_cm(ctx, fixed)
        if fcm is not None:
            cm = cm - fcm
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


def _periodic_choice(best: EffectFit, usable: list, ctx: _Ctx, fixed=()) -> EffectFit:
    """Name a periodic common-mode component: ``sync_wobble`` or ``slow_drift``, by physics.

    Both models are fitted over overlapping periods (each on its own split), and on a
    sinusoid in x they fit alike, so the ranking cannot decide. What does:

    - period: below ``DRIFT_MIN_S`` it is a sync wobble (seconds), above ``WOBBLE_MAX_S`` a
      drift (minutes);
    - waveform (read first): a wobble is a sinusoid (a harmonic of it, e.g. the 2nd, is
      allowed); a drift of a tape transport is not one: a 3rd harmonic in x stronger than the
      2nd (a triangle has 1/9) makes it a drift;
    - axes: a drift is horizontal only; a component in y (significant, >= 30 % of x, and
      itself a wobble's waveform, :func:`_wobble_waveform`: a step left by a dropout fit that
      falls short is not) is a wobble.

    Between the two period limits with neither sign, the period decides against the geometric
    midpoint of the two limits, unless the two fit equally (:func:`_tie`): then the physics
    cannot decide within this recording and the verdict is ``cannot tell`` (the diagnosis's
    final re-check, with the other chosen effects removed from the common mode first).
    """
    other = next((e for e in usable if _role(e.name) and _role(e.name) != _role(best.name)), None)
    if other is None:
        return best
    w, d = (best, other) if _role(best.name) == "wobble" else (other, best)
    role = _periodic_physics(ctx, float(best.params["period_s"]), fixed)
    if role == "wobble":
        return w
    if role == "drift":
        return d
    return w if float(best.params["period_s"]) < math.sqrt(DRIFT_MIN_S * WOBBLE_MAX_S) else d


def _periodic_physics(ctx, P: float, fixed=()) -> str:
    """``"wobble"``, ``"drift"`` or ``""`` (the physics cannot decide within this recording)
    for a periodic common mode of period ``P`` (see :func:`_periodic_choice`)."""
    if P < DRIFT_MIN_S:
        return "wobble"
    hx, hy, se = _harmonics(ctx, P, fixed)
    # the waveform first: a triangle in x is a drift's, whatever else moves y (a dropout fit
    # that falls short leaves a step in y, which is no wobble)
    if P <= WOBBLE_MAX_S and hx[2] > HARMONIC_Z * se and hx[2] >= HARMONIC_FRACTION * hx[0] and hx[2] > hx[1]:
        return "drift"
    if hy[0] > HARMONIC_Z * se and hy[0] >= 0.3 * hx[0] and _wobble_waveform(hy, se):
        return "wobble"
    if P > WOBBLE_MAX_S:
        return "drift"
    return ""


#: a y component is a wobble's only when its waveform is one: a sine, with a 2nd harmonic of at
#: most this fraction of the fundamental (the second generator's wobble has 0.3) ...
Y_H2_MAX = 0.45
#: ... and no 3rd harmonic above this fraction (a sine plus a 2nd harmonic has none; a step
#: read at a period has both: 0.54 / 0.02 for an 8 s step in a 21 s fit, 0.08 / 0.29 for 10 s)
Y_H3_MAX = 0.15


def _wobble_waveform(h: np.ndarray, se: float) -> bool:
    """Is a component with harmonic amplitudes ``h`` (3,) (standard error ``se``) a sync
    wobble's waveform: a sine, its 2nd harmonic at most ``Y_H2_MAX`` and its 3rd at most
    ``Y_H3_MAX`` of the fundamental (a harmonic within ``HARMONIC_Z`` standard errors of 0
    does not count)?"""
    def strong(k, frac):
        return h[k] > HARMONIC_Z * se and h[k] > frac * h[0]
    return not (strong(1, Y_H2_MAX) or strong(2, Y_H3_MAX))


#: segments of at least this length (s, and one period) for the spectral-line test
LINE_SEGMENT_S = 3.0
#: a wobble is a spectral line when the noise-corrected phase coherence of its segments is
#: at least this (1: the same phase in every segment; random band-limited motion gives 1/K)
LINE_COHERENCE_MIN = 0.35
#: the test needs at least this many held-out segments
LINE_SEGMENTS_MIN = 4


def _line_coherence(ctx, P: float, fixed=()) -> tuple[float, int]:
    """Is the common mode's component at period ``P`` a spectral line (a sync wobble keeps its
    phase), or the strongest bin of band-limited random motion (a vibration's phase wanders)?

    On the held-out time blocks (the period was searched on the others), cut into K segments
    of ``max(P, LINE_SEGMENT_S)``, each segment's complex amplitude ``c_k`` at ``P`` (least
    squares, x and y) gives ``R = (|sum c_k|^2 - K n) / (K (sum |c_k|^2 - K n))``, ``n`` the
    baseline's white common-mode noise in one ``|c|^2`` (``4 sigma^2 / L``): 1 for a line, 1/K
    on average for random motion. Returns (R, K); R is NaN when nothing above the noise
    is left to judge or K < ``LINE_SEGMENTS_MIN``.
    """
    sel = ctx.sel["time_held"]
    cm, t, _ = _cm(ctx.rec, sel)
    if fixed:
        fcm = _fixed_cm(ctx, fixed, "time_held")
        if fcm is not None:
            cm = cm - fcm
    fps = ctx.rec.fps
    L = int(round(max(P, LINE_SEGMENT_S) * fps))
    w = 2 * math.pi / P
    cs = []
    pos = 0
    for a, b in sel.blocks:
        n_b = b - a
        for k in range(n_b // max(L, 1)):
            i = pos + k * L
            tt, v = t[i:i + L], cm[i:i + L]
            A = np.stack([np.sin(w * tt), np.cos(w * tt), np.ones_like(tt)], 1)
            c, *_ = np.linalg.lstsq(A, v, rcond=None)
            cs.append(c[0] + 1j * c[1])                 # (2,) complex: x, y
        pos += n_b
    K = len(cs)
    if K < LINE_SEGMENTS_MIN:
        return float("nan"), K
    c = np.array(cs)
    s_all = ctx.spaces["all"]
    sig2 = np.array([math.exp(2 * s_all.base_vec[s_all.names.index(k)]) for k in ("cm_std_x", "cm_std_y")])
    noise = float(np.sum(4.0 * sig2 / L))
    num = float(np.sum(np.abs(c.sum(0)) ** 2)) - K * noise
    den = float(np.sum(np.abs(c) ** 2)) - K * noise
    if den <= 0:
        return float("nan"), K
    return num / (K * den), K


def _periodic_frames_needed(ctx, P: float, amp_px: float, fixed=()) -> float:
    """Frames that would let the waveform decide between a sinusoidal wobble and a triangular
    drift of period ``P`` and fundamental ``amp_px``: a triangle's 3rd harmonic (1/9 of its
    fundamental) must stand ``HARMONIC_Z`` standard errors out (the standard error falls as
    1/sqrt(frames)); NaN when it cannot."""
    _, _, se = _harmonics(ctx, P, fixed)
    n = ctx.rec.n_frames
    h3 = amp_px / 9.0
    if not (h3 > 0 and se > 0):
        return float("nan")
    return float(n * max((HARMONIC_Z * se / h3) ** 2, 1.0))


#: two candidates tie when their held-out gaps differ by less than this many standard errors
#: of the difference (the recording's own sampling noise, see :func:`_tie`)
TIE_Z = 2.0
#: a tie's "length that would do" is not stated beyond this many times the recording
TIE_MAX_FACTOR = 100.0


def _tie(a: EffectFit, b: EffectFit, fixed, ctx) -> tuple[bool, float, float, float]:
    """Do fits ``a`` and ``b`` (each added to ``fixed``) explain the data equally?

    Both are judged on the same held-out data: their split's held-out part when they share
    a split, else odd time blocks x the held-out features (no fit of either split has seen
    it). With ``z_a``, ``z_b`` the statistics' z of the two models
    and N statistics, the gaps differ by ``d = mean(z_b^2 - z_a^2)``; the recording's own
    sampling noise (one unit of z per statistic) moves it by ``2 sqrt(sum (z_a - z_b)^2) / N``
    (its standard error ``s``). A tie: ``|d| <= TIE_Z s``, when the held-out data holds what
    both explain (each removes >= 30 % of the held-out excess over the floor; else no tie,
    ``d`` = 0). Returns (tie, d, s, frames needed),
    the last from the z scaling as sqrt(frames): ``d / s`` grows as sqrt(frames).
    """
    held = ctx.spaces[f"{a.split}_held" if a.split == b.split else "both_held"]
    za = held.z(held.model_vec(list(fixed) + [(a.name, a.params)]))
    zb = held.z(held.model_vec(list(fixed) + [(b.name, b.params)]))
    # the held-out data must hold what the two explain (a dropout fitted on features may lie
    # in the fit blocks only): each must remove >= 30 % of its excess over the floor, else
    # it tells nothing and the ranking stands
    g0 = held.gap(list(fixed))
    ex = g0 - held.floor
    ga, gb = float(np.mean(np.where(np.isfinite(za), za, 10.0) ** 2)), float(np.mean(np.where(np.isfinite(zb), zb, 10.0) ** 2))
    if not (g0 > held.floor_hi and g0 - ga >= 0.3 * ex and g0 - gb >= 0.3 * ex):
        return False, 0.0, float("nan"), float("nan")
    ok = np.isfinite(za) & np.isfinite(zb)
    za, zb = za[ok], zb[ok]
    N = max(za.size, 1)
    d = float(np.mean(zb * zb - za * za))
    s = float(2.0 * math.sqrt(float(np.sum((za - zb) ** 2))) / N)
    tie = abs(d) <= TIE_Z * s
    r = abs(d) / s if s > 0 else 0.0
    n = ctx.rec.n_frames
    need = n * (TIE_Z / r) ** 2 if r > 0 else float("inf")
    need = float(need) if need <= TIE_MAX_FACTOR * n else float("nan")
    return bool(tie), d, s, max(need, float(n)) if math.isfinite(need) else need


#: an effect is fitted only when one of the statistics it moves (its ``GAP.stats``) stands out
#: of the baseline by more than SCREEN_Z
SCREEN_Z = 3.0
#: cycles of a period each time block must hold for a periodic model to be told from slow
#: random motion (a block whose mean is removed keeps less than a cycle of a longer period)
CYCLES_PER_BLOCK = 2.0
#: a random motion's correlation time may be at most this fraction of a block: slower, and it
#: is as much a period of a block's length as a random motion
TAU_PER_BLOCK = 0.1


def _held_shows(name: str, fixed, ctx) -> bool:
    """Does the held-out data of effect ``name``'s split hold something the ``fixed`` effects
    leave to explain, so that a lower held-out gap with it confirms it? Its gap given ``fixed``
    above its ``floor_hi``, or one of the statistics the effect moves (``GAP.stats``) beyond
    ``SCREEN_Z`` there. Without either, a held-out gap that falls is the held-out data's own
    scatter (an effect fitted to what a first one's model leaves in the fit half: a vibration
    of 0.0002 px soaking up a dropout's ramps the box leaves, the held-out blocks without the
    event): the effect is not confirmed. Signal-stage effects have their own rule (their own
    statistic standing out, ``standing``)."""
    if not fixed or _kind(name) == "signal":
        return True
    held = ctx.spaces[f"{_split(name)}_held"]
    if held.gap(list(fixed)) > held.floor_hi:
        return True
    z = held.z(held.model_vec(list(fixed)))
    stats = _gm(name).stats
    return bool(any(abs(v) > SCREEN_Z for k, v in zip(held.names, z) if math.isfinite(v) and k.startswith(stats)))


def _cannot_tell(chosen, effects, ctx, fps, n_blocks, zs, candidates, above_floor, zs_left=None) -> list:
    """What this recording is too short (or has too few features) to tell apart.

    Each item: ``effects`` (the candidates it cannot tell apart), ``reason`` (words),
    ``frames_needed`` / ``seconds_needed`` (the length that would do, NaN when no length
    would: features). The rules are the effect modules' ``GAP.cannot_tell`` (physics of the
    catalogue's models, not the fit's ranking: a periodic common mode needs
    ``CYCLES_PER_BLOCK`` cycles in each time block to be a period rather than slow random
    motion; a random motion's correlation time must be well inside a block), and a pattern
    between features needs enough features for the spatial split (``min_features_per_split``)
    when its statistics still stand out after the chosen effects (``zs_left``; a dropout's
    step explained is no pattern left between features).
    """
    out = []
    T = ctx.rec.n_frames / fps
    fc = FitContext(ctx, ctx.rec, fps, None, zs, n_blocks, effects)

    def need(seconds):
        s_ = float(max(seconds, T))
        return {"frames_needed": int(math.ceil(s_ * fps)), "seconds_needed": s_}
    for e in chosen:
        rule = _gm(e.name).cannot_tell
        item = rule(e.params, fc) if rule is not None else None
        if item:
            item = dict(item)
            sec = item.pop("seconds")
            out.append({**item, **need(sec)})
    for name, g in REGISTRY.items():
        n = g.min_features_per_split if g is not None else 0
        if not n or g.fit is None:
            continue
        few = len(ctx.A) < n or len(ctx.rec.ids) - len(ctx.A) < n
        zl = zs if zs_left is None else zs_left
        if above_floor and few and max((abs(zl.get(k, 0.0)) for k in g.stats), default=0.0) > 3.0:
            what = "a static pattern in the mean positions" if g.static else "a pattern between features"
            out.append({"effects": [name], "reason": f"{what}, but too few features for a held-out spatial split "
                        f"(>= {2 * n} needed)", "frames_needed": float("nan"), "seconds_needed": float("nan")})
    return out


def _unseen_items(ctx, fps, n_blocks, zs, chosen) -> list:
    """``cannot tell`` items of an otherwise unexplained recording: the effects whose module's
    ``GAP.unseen`` says these features cannot show what matters of them."""
    fc = FitContext(ctx, ctx.rec, fps, None, zs, n_blocks, chosen)
    out = []
    for name, g in REGISTRY.items():
        if g is None or g.unseen is None or name in [e.name for e in chosen]:
            continue
        item = g.unseen(fc)
        if item:
            item = dict(item)
            item.pop("seconds", None)
            out.append({**item, "frames_needed": float("nan"), "seconds_needed": float("nan")})
    return out


def _tie_items(ties, selected_names, fps, n_frames) -> list:
    """``cannot tell`` items of the ties still standing (the chosen effect kept)."""
    out, seen = [], set()
    for a, b, d, s, need, periodic in ties:
        if a not in selected_names or b in selected_names or (a, b) in seen:
            continue
        seen.add((a, b))
        why = (" and the physics (period range, waveform, axes) cannot tell them apart within it" if periodic
               else ", and no rule of the catalogue's physics tells them apart")
        item = {"effects": [a, b],
                "reason": f"{a} and {b} fit this recording equally (held-out gaps differ by {abs(d):.3g}, "
                          f"within {TIE_Z:g} standard errors of {s:.3g}){why}",
                "frames_needed": float("nan"), "seconds_needed": float("nan")}
        if math.isfinite(need):
            n = int(math.ceil(max(need, n_frames)))
            item.update(frames_needed=n, seconds_needed=n / fps)
        out.append(item)
    return out


def _held_key(selected) -> tuple[str, str]:
    """(held-out space key, split name) of a combination: its effects' splits (odd time blocks
    x held-out features when it mixes the two)."""
    splits = {_split(n) for n, _ in selected}
    if splits == {"time", "features"}:
        return "both_held", "time+features"
    if splits:
        key = f"{splits.pop()}_held"
        return key, key.split("_")[0]
    return "time_held", "time"


def _prune(chosen, selected, cur, fit_eval, flagged, s_all, ctx, fits, zs, n_blocks, candidates=()):
    """Backward elimination of an effect the recording cannot tell (its module's
    ``GAP.cannot_tell`` holds for its fit). Chosen first because it lowered the gap most (a
    vibration moves both axes, a dropout only y), it may carry what identifiable effects
    explain: the others are refitted without it (each order of them: the first given the
    rest as far as fitted, then once more given the others), the best other candidate is
    added to them when it lowers the gap (the one the effect had soaked up: a dropout's step),
    and the effect is dropped when that combination's gap and held-out gap (on the
    combination's own held-out split) are no higher than with it."""
    rec = ctx.rec
    for e in list(chosen):
        rule = _gm(e.name).cannot_tell
        if rule is None or len(chosen) < 2:
            continue
        fc = FitContext(ctx, rec, rec.fps, None, zs, n_blocks, chosen)
        if not rule(e.params, fc):
            continue
        rest = [c.name for c in chosen if c is not e]
        best = None
        for order in ([rest] if len(rest) < 2 else [rest, rest[::-1]]):
            got = {}
            for n in order:
                fixed = [(m, got[m].params) for m in order if m in got]
                got[n] = fit_eval(n, fixed, s_all.gap(fixed))
            # once more each given the others (the first was fitted alone)
            for n in order[:-1] if len(order) > 1 else []:
                fixed = [(m, got[m].params) for m in order if m != n]
                again = fit_eval(n, fixed, s_all.gap(fixed))
                if not flagged(again):
                    got[n] = again
            if any(flagged(x) for x in got.values()):
                continue
            combo = [(n, got[n].params) for n in rest]
            g = s_all.gap(combo)
            if best is None or g < best[0]:
                best = (g, combo, got)
        if best is None:
            continue
        g, combo, got = best
        # one more round: the candidate the effect had soaked up, given the refitted others,
        # and the others once more given it
        new = [x for x in (fit_eval(c, combo, g) for c in candidates
                           if c != e.name and c not in got and _kind(c) != "signal") if not flagged(x)]
        new.sort(key=lambda x: x.gap_after)
        # accepted as the selection accepts an effect: 30 % of the excess over the floor removed,
        # its held-out gap lower, and its held-out data holding something to confirm it
        if new and len(combo) < 3 and g - new[0].gap_after >= 0.3 * (g - s_all.floor) \
                and new[0].heldout_gap_after < new[0].heldout_gap_before and _held_shows(new[0].name, combo, ctx):
            add = new[0]
            got2 = dict(got)
            got2[add.name] = add
            for n in rest:
                fixed = [(m, got2[m].params) for m in got2 if m != n]
                again = fit_eval(n, fixed, s_all.gap(fixed))
                if not flagged(again):
                    got2[n] = again
            combo2 = [(n, got2[n].params) for n in rest + [add.name]]
            g2 = s_all.gap(combo2)
            if g2 < g:
                g, combo, got = g2, combo2, got2
                rest = rest + [add.name]
        held = ctx.spaces[_held_key(combo)[0]]
        if not (g <= cur and held.gap(combo) <= held.gap(selected)):
            continue
        e.selected = False
        fits[e.name] = e
        chosen = [got[n] for n in rest]
        for c in chosen:
            c.selected = True
            c.note = (c.note + "; " if c.note else "") + f"refitted without {e.name} (which the recording " \
                "cannot tell, and the others explain as well)"
            fits[c.name] = c
        selected, cur = combo, g
    return chosen, selected, cur


def _line_first(chosen, selected, cur, fit_eval, flagged, s_all, ctx, fits):
    """When a wobble and a ``vibration`` are both chosen, refit them line first: the wobble
    given the other chosen effects without the vibration, then the vibration given the
    wobble, then the wobble again given that vibration (when it fits better); kept when the
    gap and the held-out gap are no higher than the chosen order's (the vibration fitted
    first may have stretched its correlation time to carry the line). Then each other chosen
    effect is refitted once given the new pair (one coordinate pass: it was fitted beside the
    stretched vibration), kept when the gap falls and its own held-out gap does not rise."""
    names = [n for n, _ in selected]
    wob = next((n for n in names if _role(n) == "wobble"), None)
    if wob is None or "vibration" not in names:
        return chosen, selected, cur
    rest = [x for x in selected if x[0] not in (wob, "vibration")]
    w2 = fit_eval(wob, rest, s_all.gap(rest))
    if flagged(w2):
        return chosen, selected, cur
    v2 = fit_eval("vibration", rest + [(w2.name, w2.params)], w2.gap_after)
    # and the wobble once more given that vibration (fitted alone it also took the
    # vibration's share of the motion)
    w3 = fit_eval(wob, rest + [(v2.name, v2.params)], v2.gap_after)
    if not flagged(w3) and w3.gap_after <= v2.gap_after:
        w2 = w3
    new = {wob: w2, "vibration": v2}
    combo = [(new[n].name, new[n].params) if n in new else x for n, x in zip(names, selected)]
    g = s_all.gap(combo)
    held = ctx.spaces["time_held"]
    if not (g <= cur and held.gap(combo) <= held.gap(selected)):
        return chosen, selected, cur
    for e2 in new.values():
        e2.note = (e2.note + "; " if e2.note else "") + "refitted with the spectral line first (the wobble before " \
            "the vibration)"
    # one coordinate pass: the other chosen effects were fitted while the vibration still
    # carried the line (camera_sync's line jitter came out 17 % short); each is refitted once
    # given the new pair and kept when the gap falls and its held-out gap does not rise
    for n in names:
        if n in new:
            continue
        fixed = [y for y in combo if y[0] != n]
        e3 = fit_eval(n, fixed, g)
        held_n = ctx.spaces[f"{_split(n)}_held"]
        if flagged(e3) or not (e3.gap_after < g and e3.heldout_gap_after <= held_n.gap(combo)):
            continue
        e3.note = (e3.note + "; " if e3.note else "") + "refitted after the spectral line first"
        new[n] = e3
        combo = [(n, e3.params) if y[0] == n else y for y in combo]
        g = e3.gap_after
    out = []
    for e in chosen:
        if e.name in new:
            e.selected = False
            e2 = new[e.name]
            e2.selected = True
            fits[e2.name] = e2
            out.append(e2)
        else:
            out.append(e)
    return out, combo, g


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

    Runs with one BLAS thread (:func:`vps_centroid.blas.one_blas_thread`), as the batch's
    workers do: the same sums in the same order, so a serial run and a batch run agree to the
    last bit, and no idle BLAS thread spin-waits on a loaded machine.
    """
    with one_blas_thread():
        return _diagnose(rec, baseline, camera, target, replicas=replicas, n_blocks=n_blocks, seed=seed,
                         progress=progress, max_effects=max_effects)


def _diagnose(rec, baseline, camera, target, *, replicas, n_blocks, seed, progress, max_effects) -> Diagnosis:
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
    ctx.baseline = baseline
    fps = rec.fps
    s_all = ctx.spaces["all"]
    zs = dict(zip(s_all.names, s_all.z(s_all.base_vec)))
    # effects the gap does not fit: measured into the baseline or not identifiable
    not_ident = {n: g.not_fitted for n, g in REGISTRY.items() if g is not None and g.fit is None and g.not_fitted}
    # screening: an effect is fitted only when a statistic it moves stands out of the
    # baseline (|z| > SCREEN_Z; signal effects: z > 3 or their own rule); the others are
    # reported as showing no sign. Centroid-moving effects first, then the signal stage.
    candidates = []
    fc = FitContext(ctx, rec, fps, None, zs, n_blocks)
    ctx.wave = None
    for kind in ("centroid", "signal"):
        for name, g in REGISTRY.items():
            if g is None or g.fit is None or g.kind != kind:
                continue
            if g.screen is not None:
                ok, why = g.screen(zs, fc)
            elif kind == "signal":
                zmax = max((v for k, v in zs.items() if k.startswith(g.stats)), default=0.0)
                ok, why = zmax > 3.0, f"not fitted: no sign in this recording (largest z = {zmax:.1f})"
            else:
                zmax = max((abs(v) for k, v in zs.items() if k.startswith(g.stats)), default=0.0)
                ok = zmax > SCREEN_Z
                why = (f"not fitted: no sign in this recording (the statistics it moves are as predicted, "
                       f"largest |z| = {zmax:.1f})")
            if ok:
                candidates.append(name)
            else:
                not_ident[name] = why
    wave = ctx.wave
    signal.wave = wave
    for name, g in REGISTRY.items():
        n = g.min_features_per_split if g is not None and g.fit is not None else 0
        if n and (len(ctx.A) < n or len(rec.ids) - len(ctx.A) < n):
            if name in candidates:
                candidates.remove(name)
            not_ident[name] = "not identifiable: too few features for a spatial split"
    gap0 = s_all.gap([])
    floor, floor_hi = s_all.floor, s_all.floor_hi
    selected: list[tuple[str, dict]] = []
    fits: dict[str, EffectFit] = {}
    chosen: list[EffectFit] = []
    confounders = []
    cur = gap0
    ties = []    # (chosen, tied with, gap difference, its standard error, frames needed, periodic pair)

    def flagged(e):
        return bool(e.note) and ("confounder" in e.note or "rather than" in e.note or "trend" in e.note
                                 or "no significant" in e.note)

    def fit_eval(name, fixed, before):
        params, note = _fit_effect(name, ctx, fixed, rec, fps, progress)
        if _role(name) and wave is not None:
            al = _wave_alias(params["period_s"], wave.frequency_hz, fps)
            if al:
                note = al
        if _role(name) == "wobble" and not note:
            # a sync wobble is a spectral line: its phase holds from segment to segment
            R, K = _line_coherence(ctx, float(params["period_s"]), fixed)
            if R < LINE_COHERENCE_MIN:
                note = (f"the component at {float(params['period_s']):.3g} s is no spectral line (phase "
                        f"coherence {R:.2f} over {K} held-out segments; a wobble keeps its phase, 1.0): the "
                        f"strongest part of band-limited random motion rather than a sync wobble")
        held = ctx.spaces[f"{_split(name)}_held"]
        return EffectFit(name, params, before, s_all.gap(fixed + [(name, params)]), held.gap(fixed),
                         held.gap(fixed + [(name, params)]), _split(name), note=note)

    def standing():
        # signal-stage candidates whose own statistic (one of ~100) still stands out of the
        # model: the mean z^2 of the rest can sit under floor_hi with a cable's edge ratio at z = 5
        zl = dict(zip(s_all.names, s_all.z(s_all.model_vec(selected))))
        return [n for n in candidates if _kind(n) == "signal" and n not in [m for m, _ in selected]
                and max((zl.get(k, 0.0) for k in _gm(n).stats), default=0.0) > SCREEN_Z]

    for rnd in range(max_effects):
        left = standing() if cur <= floor_hi else None
        if left == []:
            break
        round_fits = []
        for name in (candidates if left is None else left):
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
                and "frame alias" not in round_fits[0].note and "no spectral line" not in round_fits[0].note:
            confounders.append(f"{round_fits[0].name}: {round_fits[0].note}")
        usable = [e for e in round_fits if not flagged(e)]
        if not usable:
            break
        best = usable[0]
        if _role(best.name):
            best = _periodic_choice(best, usable, ctx, selected)
        ok = (cur - best.gap_after >= 0.3 * (cur - floor) and best.heldout_gap_after < best.heldout_gap_before
              and _held_shows(best.name, selected, ctx))
        if ok:
            # any other candidate that would be accepted too and fits the held-out data as well
            # (a wobble / drift pair is left to the physics re-check after the selection)
            for e in usable:
                if e is best or (_role(e.name) and _role(best.name)) \
                        or not cur - e.gap_after >= 0.3 * (cur - floor):
                    continue
                t_, d_, s_, need_ = _tie(best, e, selected, ctx)
                if t_:
                    ties.append((best.name, e.name, d_, s_, need_, False))
        if not ok and selected:
            # polish: an effect chosen first may have absorbed part of what a newcomer explains
            # (a correlated vibration soaking up a wobble); refit the chosen ones given each of
            # the round's two best newcomers and judge the combination
            for cand in [best] + [e for e in usable if e is not best][:1]:
                kept = [fit_eval(n, [x for x in selected if x[0] != n] + [(cand.name, cand.params)], cur)
                        for n, _ in selected]
                combo = [(e.name, e.params) for e in kept] + [(cand.name, cand.params)]
                g = s_all.gap(combo)
                held_c = ctx.spaces[f"{_split(cand.name)}_held"]
                if cur - g >= 0.3 * (cur - floor) and held_c.gap(combo) < held_c.gap(selected) \
                        and _held_shows(cand.name, selected, ctx):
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
                if trial and trial[0].gap_after < 0.8 * cur and trial[0].heldout_gap_after < trial[0].heldout_gap_before \
                        and _held_shows(trial[0].name, others, ctx):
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
    # a spectral line is a wobble's: a correlated vibration chosen before the wobble may have
    # soaked up the line (its correlation time stretched towards the period, the wobble fitted
    # small); refit the wobble without the vibration, then the vibration given it, and keep
    # that order when the combination fits at least as well
    chosen, selected, cur = _line_first(chosen, selected, cur, fit_eval, flagged, s_all, ctx, fits)
    # an effect the recording cannot tell (its cannot-tell rule holds: a correlation time as
    # long as a block) may be carrying what the others explain (a slow vibration soaking up a
    # dropout's step): dropped when the others, refitted without it, fit as well
    chosen, selected, cur = _prune(chosen, selected, cur, fit_eval, flagged, s_all, ctx, fits, zs, n_blocks,
                                   candidates)
    # physics re-check of a chosen periodic effect against the other role, given the other
    # chosen effects (in the round it was chosen, a dropout's step in y not yet fitted can read
    # as a y component): when the two fit equally, the physics decides, or nothing does
    for i in range(len(chosen)):
        e = chosen[i]
        role = _role(e.name)
        alt_name = next((c for c in candidates if role and _role(c) and _role(c) != role
                         and c not in [n for n, _ in selected]), None)
        if alt_name is None:
            continue
        others = [x for x in selected if x[0] != e.name]
        alt = fit_eval(alt_name, others, s_all.gap(others))
        if flagged(alt):
            continue
        P = float(e.params["period_s"])
        phys = _periodic_physics(ctx, P, others)
        t_, d_, s_ = False, 0.0, 0.0
        if not phys:
            # the physics cannot decide: the held-out data does (d_ < 0: the other role fits
            # better), unless the two fit it equally
            t_, d_, s_, _ = _tie(e, alt, others, ctx)
            if not t_ and d_ < 0:
                phys = _role(alt_name)
        if phys == _role(alt_name):
            e.selected, alt.selected = False, True
            fits[e.name], fits[alt.name] = e, alt
            chosen[i] = alt
            selected = [(c.name, c.params) for c in chosen]
            cur = s_all.gap(selected)
        elif not phys and t_:
            w_ = e if role == "wobble" else alt
            amp = float(w_.params.get("amplitude_x_px", 0.0))
            need_ = _periodic_frames_needed(ctx, P, amp, others)
            ties.append((e.name, alt.name, d_, s_, need_, True))
            fits.setdefault(alt.name, alt)
    effects = chosen + sorted([e for n, e in fits.items() if not e.selected], key=lambda e: e.gap_after)
    key, split_name = _held_key(selected)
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
    cannot = _tie_items(ties, [n for n, _ in selected], fps, rec.n_frames) + \
        _cannot_tell(chosen, effects, ctx, fps, n_blocks, zs, candidates, gap0 > floor_hi,
                     zs_left=dict(zip(s_all.names, s_all.z(s_all.model_vec(selected)))))
    verdict = decide(selected, hb, ha, held.floor_hi, cannot, heldout_floor=held.floor, remaining=remaining_z)
    if verdict == "unexplained":
        # an effect these features cannot show (a lens on a 3x3 target) is not excluded
        cannot = _unseen_items(ctx, fps, n_blocks, zs, chosen)
        if cannot:
            verdict = decide(selected, hb, ha, held.floor_hi, cannot, heldout_floor=held.floor, remaining=remaining_z)
    unexplained = verdict in ("unexplained", "partly explained")
    modes, mode_text = {}, ""
    if unexplained:
        # where an unexplained residual lies, in physical modes (none of them a catalogue effect)
        modes = decompose(rec.xy, [r.xy for r in reps], rec.t_s, ctx.sel["all"].blocks, np.nanmean(rec.xy, 0),
                          float(np.nanmedian(reps[0].radius_px)), _sine_fit)
        if modes["excess_energy"] > 0 and modes["shares"][modes["top"]] >= MODE_SHARE_MIN:
            mode_text = mode_sentence(modes)
    text = sentence(verdict, [n for n, _ in selected], where=where, remaining=remaining, cannot=cannot,
                    modes=mode_text)
    return Diagnosis(verdict=verdict, verdict_text=text, cannot_tell=cannot,
                     where=where, effects=effects, diagnosis=[n for n, _ in selected], unexplained=unexplained,
                     floor=floor, gap=gap0, gap_after=cur,
                     heldout={"split": SPLIT_TEXT[split_name], "gap_before": hb, "gap_after": ha,
                              "floor": held.floor, "floor_hi": held.floor_hi},
                     not_identifiable=not_ident, confounders=confounders, remaining=remaining,
                     baseline=baseline.describe(), residual_modes=modes,
                     stats={"names": s_all.names, "recording": s_all.rec_vec.tolist(),
                            "baseline": s_all.base_vec.tolist(), "u": s_all.u.tolist(),
                            "after": s_all.model_vec(selected).tolist(), "floor_hi": floor_hi,
                            "floor_values": s_all.floor_values, "block_len": ctx.sel["all"].block_len})
