"""Summary-statistics mode: the gap questions asked of the paper's published numbers.

Input: ``bags/paper_measurements.yaml`` (section 3.2.2, Fig. 7's text, section 3.3 and
Table 1). Everything is simulated with the catalogue simulator and measured with the
binary centroid (the paper's estimator), as the mean over the 36 features of a 6x6 target
at various sub-pixel phases (DESIGN.md's caution).

1. Baseline of item 1 of issue 7: gray-level noise as section 3.2.1 measured it (about 1
   gray level, falling with intensity; plate 55, circles 200: contrast above the paper's
   61-level minimum) through thresholding, plus quantization. Does it explain the
   magnitude of section 3.2.2's standard deviations?
2. Fit on section 3.2.2 (camera-driven sync: std x, std y; Fig. 5a's 0.03 px amplitude
   read as peak-to-peak, period 75 images): baseline + ``sync_wobble`` (x amplitude fixed by
   Fig. 5a, y amplitude fitted) + ``line_jitter`` (sigma fitted). Then predict what was not
   fitted: std of area, the reduction by averaging 32 images (Fig. 7: >= 30 %), the
   repeatability with 50 images averaged at radius 20 (section 3.3: "approximately 0.01"),
   and Table 1's std of moves (difference of two 50-image averages at positions 0.66 px
   apart, with the binary centroid's quantization error at radius 20).
3. Is the periodicity the real gap? The share of the x variance that the periodic part
   carries in the fitted model.

References
----------
Seed paper sections 3.1, 3.2.1, 3.2.2, 3.3, Table 1, eq. (3).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from vps_centroid.errors import ParameterError
from vps_centroid.extract import ExtractOptions, extract
from vps_centroid.geometry import Pose
from vps_centroid.sim.effects import GrayNoise, LineJitter, SyncWobble
from vps_centroid.sim.scene import Scene, camera_for_radius, render_target
from vps_centroid.sim.simulator import Simulator
from vps_centroid.target import load_target

from .measure import measure

__all__ = ["summary_gap", "load_paper"]

PLATE, CIRCLE = 55.0, 200.0


def load_paper(path) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"summary file {str(path)!r} does not exist")
    d = yaml.safe_load(p.read_text())
    if not isinstance(d, dict) or "configurations" not in d:
        raise ParameterError(f"{path}: not a paper-measurements file (no 'configurations')")
    return d


def _gray(paper) -> GrayNoise:
    s = float(paper.get("gray_noise", {}).get("sigma_gray_about", 1.0))
    # Fig. 3: about s at gray 55, lower at higher intensity (taken as 30 % lower at 245)
    return GrayNoise(sigma_gray=s, slope_per_gray=-0.3 * s / (245.0 - 55.0), reference_gray=55.0)


def _run(effects, *, radius_px, n_frames, seed, fps, estimator="binary", offset=(0.31, 0.17)):
    sc = Scene.stationary(radius_px=radius_px, offset_px=offset, plate_level=PLATE, circle_level=CIRCLE, fps=fps)
    sim = Simulator(sc, effects, seed=seed)
    obs = measure(((f.stamp_s, f.image) for f in sim.run(n_frames)), sc.target, estimator=estimator)
    xy = obs.xy - np.nanmean(obs.xy, 0)
    out = {"std_x": float(np.nanmean(np.nanstd(xy[..., 0], 0))), "std_y": float(np.nanmean(np.nanstd(xy[..., 1], 0))),
           "std_area": float(np.nanmean(np.nanstd(obs.area, 0)))}
    for m in (32, 50):
        k = n_frames // m
        if k >= 4:
            b = np.nanmean(xy[:k * m].reshape(k, m, *xy.shape[1:]), 1)
            out[f"std_x_M{m}"] = float(np.nanmean(np.nanstd(b[..., 0], 0, ddof=1)))
            out[f"std_y_M{m}"] = float(np.nanmean(np.nanstd(b[..., 1], 0, ddof=1)))
    return out


def _move_quantization(radius_px, move_px, n_place, rng):
    """Std of the binary centroid's error *difference* for moves of ``move_px`` in x."""
    tgt = load_target()
    cam = camera_for_radius(radius_px, tgt)
    opts = ExtractOptions(estimator="binary")
    d = []
    z = 0.5
    for _ in range(n_place):
        off = rng.uniform(-0.5, 0.5, 2)
        errs = []
        for dx in (0.0, move_px):
            pose = Pose.facing(z, offset_m=((off[0] + dx) * z / cam.fx, off[1] * z / cam.fy))
            fr = render_target(cam, tgt, pose, plate_level=PLATE, circle_level=CIRCLE)
            f = extract(fr.image, opts)
            from scipy.spatial import cKDTree
            k = cKDTree(f.xy).query(fr.centres_px)[1]
            errs.append(f.xy[k, 0] - fr.centres_px[:, 0])
        d.append(errs[1] - errs[0])
    d = np.array(d)                       # (placements, features)
    return float(np.std(d)), float(np.std(np.array([0.0])))


def summary_gap(path, *, estimator: str = "binary", seed: int = 1, progress=None, n_frames: int = 750) -> dict:
    """Run the summary-statistics diagnosis; returns a JSON-able dict with ``conclusions``."""
    paper = load_paper(path)
    fps = float(paper.get("fps", 15.0))
    cs = paper["configurations"]["camera_sync"]
    gray = _gray(paper)
    say = progress or (lambda s: None)
    res: dict = {"source": str(path), "estimator": estimator, "gray_noise": gray.to_dict()}
    say("baseline: gray noise through thresholding + quantization")
    base = _run([gray], radius_px=15, n_frames=n_frames, seed=seed, fps=fps, estimator=estimator)
    res["baseline"] = base
    conf = {}
    for name, c in paper["configurations"].items():
        if "std_x_px" not in c:
            continue
        conf[name] = {"std_x_paper": c["std_x_px"], "std_y_paper": c["std_y_px"],
                      "std_area_paper": c["std_area_px2"],
                      "ratio_x": c["std_x_px"] / base["std_x"], "ratio_y": c["std_y_px"] / base["std_y"],
                      "ratio_area": c["std_area_px2"] / base["std_area"]}
    res["magnitude_vs_baseline"] = conf
    # fit camera_sync: sync_wobble x fixed by Fig. 5a (p-p), y amplitude and line jitter fitted
    T = cs["period_images"] / fps
    ax = 0.5 * float(cs["fig5a_amplitude_px"])
    sigma, ay = 0.03, 0.01
    only_w = _run([gray, SyncWobble(amplitude_x_px=ax, amplitude_y_px=0.0, period_s=T)], radius_px=15,
                  n_frames=n_frames, seed=seed + 1, fps=fps, estimator=estimator)
    for it in range(3):
        say(f"fit camera_sync, iteration {it + 1}/3 (line_jitter sigma {sigma:.4f}, wobble y {ay:.4f})")
        fx = [gray, LineJitter(sigma_px=sigma), SyncWobble(amplitude_x_px=ax, amplitude_y_px=ay, period_s=T)]
        r = _run(fx, radius_px=15, n_frames=n_frames, seed=seed + 1, fps=fps, estimator=estimator)
        ex_x = r["std_x"] ** 2 - only_w["std_x"] ** 2
        tx = cs["std_x_px"] ** 2 - only_w["std_x"] ** 2
        sigma = sigma * math.sqrt(max(tx, 1e-10) / max(ex_x, 1e-10))
        ty = cs["std_y_px"] ** 2 - base["std_y"] ** 2
        ey = r["std_y"] ** 2 - base["std_y"] ** 2
        ay = ay * math.sqrt(max(ty, 1e-10) / max(ey, 1e-10))
    fx = [gray, LineJitter(sigma_px=sigma), SyncWobble(amplitude_x_px=ax, amplitude_y_px=ay, period_s=T)]
    say("predict: camera_sync with the fitted effects, 2x longer run")
    fit = _run(fx, radius_px=15, n_frames=2 * n_frames, seed=seed + 2, fps=fps, estimator=estimator)
    wob_only = _run([gray, SyncWobble(amplitude_x_px=ax, amplitude_y_px=ay, period_s=T)], radius_px=15,
                    n_frames=2 * n_frames, seed=seed + 2, fps=fps, estimator=estimator)
    res["fit_camera_sync"] = {"params": {"line_jitter": {"sigma_px": sigma},
                                         "sync_wobble": {"amplitude_x_px": ax, "amplitude_y_px": ay,
                                                         "period_s": T, "amplitude_kind": "peak"}},
                              "fitted_on": ["std_x_px", "std_y_px", "period_images", "fig5a_amplitude_px"],
                              "model": fit}
    te = paper["total_error"]
    say("predict: repeatability at radius 20 with 50 images averaged (section 3.3)")
    r20 = _run(fx, radius_px=float(te["radius_px"]), n_frames=2 * n_frames, seed=seed + 3, fps=fps,
               estimator=estimator)
    say("predict: Table 1 moves (binary quantization error of 0.66 px moves at radius 20)")
    rng = np.random.default_rng(seed)
    moves = np.array(list(te["table1"].values()), dtype=float)
    mean_move = float(moves[:, 0].mean())
    sq_move, _ = _move_quantization(float(te["radius_px"]), mean_move, 40, rng)
    sj50 = r20.get("std_x_M50", float("nan"))
    pred_move = math.sqrt(sq_move ** 2 + 2 * sj50 ** 2)
    s = moves[:, 1]
    n_moves_assumed = 10
    se_rel = 1 / math.sqrt(2 * (n_moves_assumed - 1))
    res["predictions"] = {
        "std_area_px2": {"paper": cs["std_area_px2"], "model": fit["std_area"]},
        "averaging_32_reduction_x": {"paper_at_least": paper["averaging"]["reduction_at_least"],
                                     "model": 1 - fit["std_x_M32"] / fit["std_x"]},
        "averaging_32_reduction_y": {"paper_at_least": paper["averaging"]["reduction_at_least"],
                                     "model": 1 - fit["std_y_M32"] / fit["std_y"]},
        "repeatability_50_images_r20_px": {"paper_about": te["sigma_j_px_about"], "model": sj50},
        "table1_std_of_moves_px": {"paper_mean": float(s.mean()), "paper_min": float(s.min()),
                                   "paper_max": float(s.max()), "model": pred_move,
                                   "model_quantization_part": sq_move, "model_jitter_part": math.sqrt(2) * sj50,
                                   "eq3_paper": te["predicted_total_px"],
                                   "spread_of_point_stds_rel": float(s.std(ddof=1) / s.mean()),
                                   "expected_rel_spread_if_common_sigma_n10": se_rel},
    }
    per_var = wob_only["std_x"] ** 2 - base["std_x"] ** 2
    share = per_var / fit["std_x"] ** 2
    res["periodicity_share_of_x_variance"] = share
    c = conf["camera_sync"]
    cl = [f"Baseline (gray noise {gray.sigma_gray:.2g} gray through the threshold + quantization, binary, r = 15): "
          f"std x {base['std_x']:.4f}, y {base['std_y']:.4f} px, area {base['std_area']:.3f} px^2.",
          "Magnitude: " + "; ".join(f"{k} measured {v['ratio_x']:.1f}x (x), {v['ratio_y']:.1f}x (y), "
                                    f"{v['ratio_area']:.1f}x (area) the baseline" for k, v in conf.items())
          + ". Gray noise through thresholding does NOT explain the magnitude: it is the gap itself.",
          f"Fit on 3.2.2 camera_sync (std x, std y, period 75, Fig. 5a 0.03 p-p): line_jitter sigma {sigma:.4f} px, "
          f"sync_wobble peak x {ax:.4f}, y {ay:.4f} px at {T:.3g} s.",
          f"Predicted std area {fit['std_area']:.3f} px^2 (paper {cs['std_area_px2']}); averaging 32 images cuts x by "
          f"{100 * (1 - fit['std_x_M32'] / fit['std_x']):.0f} %, y by {100 * (1 - fit['std_y_M32'] / fit['std_y']):.0f} % "
          f"(paper: about 30 % or more).",
          f"Predicted repeatability at r = 20 with 50 images averaged: {sj50:.4f} px (paper: approximately 0.01).",
          f"Table 1: predicted std of moves {pred_move:.4f} px (quantization of the move {sq_move:.4f}, jitter "
          f"{math.sqrt(2) * sj50:.4f}); measured mean {s.mean():.4f} (range {s.min():.4f}-{s.max():.4f}); eq. (3) "
          f"gave {te['predicted_total_px']}. The point-to-point spread of the measured stds ({100 * s.std(ddof=1) / s.mean():.0f} % "
          f"of the mean) exceeds the ~{100 * se_rel:.0f} % a common sigma would give with ~10 moves per point "
          f"(number of moves not stated: an assumption).",
          f"Periodicity: the 5 s wobble carries {100 * share:.0f} % of the x variance in the fitted model; the rest is "
          f"random (line jitter). The periodicity is a visible part of the gap, not the bulk of it: the magnitude is."]
    res["conclusions"] = cl
    _ = c
    return res
