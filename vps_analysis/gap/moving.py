"""Gap diagnosis of a recording of a moving target (e.g. the hand-held BoofCV video).

With the target moving, whole-frame motion is the target's own, so the temporal effects of
the catalogue (sync wobble, drift, vibration, dropout) cannot be told from the hand: they are
reported as not identifiable. What remains is the per-frame residual of the centroids
after a pose fit through the CameraInfo, its rms per axis, its radial (rho^3) pattern
(``lens_distortion``), and its persistence between frames. The baseline simulates every
identified frame at its fitted pose (gray levels and noise measured from the images:
noise from the residual of each flat-region pixel against its 4 neighbours, var = 1.25
sigma^2 for white noise), measured the same way; ``lens_distortion`` k1 is fitted through
the proxy (projected displacement at each frame's pose, then the same per-frame pose fit).

References
----------
Seed paper section 2 (camera geometry, lens), 3.2.1 (gray noise).
"""
from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import optimize

from vps_centroid.camera import CameraModel
from vps_centroid.extract import ExtractOptions, extract, gray_levels
from vps_centroid.geometry import Pose
from vps_centroid.identify import identify
from vps_centroid.sim.effects import GrayNoise, LensDistortion
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator
from vps_centroid.target import Target

__all__ = ["measure_moving", "diagnose_moving"]

MIN_IDS = 12


def _pose(camera, target, ids, xy):
    obj = target.points()[ids].astype(np.float64)
    ok, rv, tv = cv2.solvePnP(obj, xy.reshape(-1, 1, 2), camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE)
    ok, rv, tv = cv2.solvePnP(obj, xy.reshape(-1, 1, 2), camera.K, camera.D, rv, tv, True, cv2.SOLVEPNP_ITERATIVE)
    proj, _ = cv2.projectPoints(obj, rv, tv, camera.K, camera.D)
    return rv.ravel(), tv.ravel(), xy - proj.reshape(-1, 2)


def measure_moving(frames, target: Target, camera: CameraModel, *, estimator="weighted", polarity=None,
                   stride: int = 1):
    """Per identified frame: ids, centroids, pose, residuals; plus levels and a noise estimate."""
    pol = polarity or target.polarity
    opts = ExtractOptions(estimator=estimator, polarity=pol)
    out = []
    lv, noise = [], []
    for k, (t, img) in enumerate(frames):
        if k % stride:
            continue
        f = extract(img, opts)
        if len(f) < MIN_IDS:
            continue
        idn = identify(f, target, image_size=(img.shape[1], img.shape[0]))
        if not idn or len(idn.ids) < MIN_IDS:
            continue
        ids = np.asarray(idn.ids)
        xy = np.asarray(idn.image_xy, dtype=np.float64)
        rv, tv, e = _pose(camera, target, ids, xy)
        out.append({"t": t, "ids": ids, "xy": xy, "rvec": rv, "tvec": tv, "res": e})
        g = gray_levels(img, polarity=pol)
        if g is not None:
            lv.append((g.background, g.foreground))
        fimg = img.astype(np.float64)
        nb = 0.25 * (fimg[:-2, 1:-1] + fimg[2:, 1:-1] + fimg[1:-1, :-2] + fimg[1:-1, 2:])
        d = fimg[1:-1, 1:-1] - nb
        flat = np.abs(fimg[1:-1, 1:-1] - (g.background if g is not None else fimg.mean())) < 6
        if flat.sum() > 500:
            noise.append(float(np.median(np.abs(d[flat]))) * 1.4826 / math.sqrt(1.25))
    lev = np.median(np.array(lv), 0) if lv else (200.0, 40.0)
    return out, (float(lev[0]), float(lev[1])), float(np.median(noise)) if noise else 0.0


def _stats(frames_res, camera):
    """rms x, y (log px), radial coefficient (px at rho_max), frame-to-frame persistence."""
    e = np.concatenate([f["res"] for f in frames_res])
    xy = np.concatenate([f["xy"] for f in frames_res])
    c = np.array([camera.cx, camera.cy])
    d = xy - c
    rho = np.linalg.norm(d, axis=1)
    u = d / np.maximum(rho, 1e-9)[:, None]
    er = np.sum(e * u, 1)
    rmax = 0.5 * math.hypot(camera.width, camera.height)
    b = (rho / rmax) ** 3
    A = np.stack([b, np.ones_like(b)], 1)
    coef = float(np.linalg.lstsq(A, er, rcond=None)[0][0])
    pers = []
    for a, b2 in zip(frames_res[:-1], frames_res[1:]):
        common, ia, ib = np.intersect1d(a["ids"], b2["ids"], return_indices=True)
        if common.size >= MIN_IDS:
            x, y = a["res"][ia].ravel(), b2["res"][ib].ravel()
            x, y = x - x.mean(), y - y.mean()
            pers.append(float(np.dot(x, y) / math.sqrt(np.dot(x, x) * np.dot(y, y) + 1e-30)))
    return {"rms_x": math.log(float(np.sqrt(np.mean(e[:, 0] ** 2)))), "rms_y": math.log(float(np.sqrt(np.mean(e[:, 1] ** 2)))),
            "radial_coef": coef, "persistence": float(np.mean(pers)) if pers else float("nan")}


#: sub-pixels per pixel side of the baseline's rendering. Its edge sampling leaves a fixed error at
#: each pose, which the baseline would predict as residual: at 4 that was 0.0051 px a frame, more
#: than a clean robot recording's whole residual (0.0035 px, rendered at 8), and "unexplained" on a
#: clean simulation. At 8 (the robot recording writer's default) a clean recording gives "no gap"
#: (0.114, floor 0.353); at 16 on a 16-rendered one too (0.376, floor 0.401), at 4.4x the CPU.
BASELINE_SUPERSAMPLE = 8


def _simulate(rec, camera, target, levels, noise, seed, estimator, polarity, k1=0.0):
    poses = tuple(Pose.from_rvec_tvec(f["rvec"], f["tvec"]) for f in rec)
    plate, circle = levels
    sc = Scene(camera, target, poses, fps=25.0, plate_level=float(np.clip(plate, 0, 255)),
               circle_level=float(np.clip(circle, 0, 255)), supersample=BASELINE_SUPERSAMPLE)
    fx = [GrayNoise(sigma_gray=max(noise, 0.0))] + ([LensDistortion(k1=k1)] if k1 else [])
    sim = Simulator(sc, fx, seed=seed)
    frames = ((f.stamp_s, f.image) for f in sim.run(len(poses)))
    return measure_moving(frames, target, camera, estimator=estimator, polarity=polarity)[0]


def _lens_proxy(reps, camera, target, k1):
    """Each replica frame's centroids moved by the k1 displacement at its pose, pose refitted."""
    out = []
    cam1 = LensDistortion(k1=k1).distort(camera)
    for rep in reps:
        fr = []
        for f in rep:
            pts = Pose.from_rvec_tvec(f["rvec"], f["tvec"]).apply(target.points()[f["ids"]])
            xy = f["xy"] + cam1.project(pts) - camera.project(pts)
            rv, tv, e = _pose(camera, target, f["ids"], xy)
            fr.append({**f, "xy": xy, "res": e})
        out.append(fr)
    return out


def diagnose_moving(frames, target: Target, camera: CameraModel, *, estimator="weighted", polarity=None,
                    replicas: int = 3, seed: int = 1, progress=None, stride: int = 1) -> dict:
    say = progress or (lambda s: None)
    say("measure the recording (per-frame identification and pose)")
    rec, levels, noise = measure_moving(frames, target, camera, estimator=estimator, polarity=polarity,
                                        stride=stride)
    if len(rec) < 5:
        from vps_centroid.errors import RecordingError
        raise RecordingError(f"the target was identified (>= {MIN_IDS} circles) in only {len(rec)} frames")
    reps = []
    for k in range(replicas):
        say(f"baseline replica {k + 1}/{replicas} ({len(rec)} frames at the fitted poses)")
        reps.append(_simulate(rec, camera, target, levels, noise, seed + k, estimator, polarity))
    names = ["rms_x", "rms_y", "radial_coef", "persistence"]
    rs = _stats(rec, camera)
    rep_s = [_stats(r, camera) for r in reps if len(r) >= 5]
    R = len(rep_s)
    rv = np.array([[s[n] for n in names] for s in rep_s])
    u0 = np.array([0.03, 0.03, 0.002, 0.02])
    u = np.sqrt(rv.var(0, ddof=1) * (1 + 1 / R) + u0 ** 2)
    recv = np.array([rs[n] for n in names])

    def gap(model):
        z = (recv - model) / u
        return float(np.mean(z * z)), z
    base = rv.mean(0)
    g0, z0 = gap(base)
    loo = [float(np.mean(((rv[k] - np.delete(rv, k, 0).mean(0)) / u) ** 2)) for k in range(R)]
    floor = float(np.mean(loo))

    def lens_gap(k1):
        p = _lens_proxy(reps, camera, target, k1)
        m = np.array([[_stats(r, camera)[n] for n in names] for r in p]).mean(0)
        return gap(m)[0], m
    say("fit lens_distortion k1")
    r = optimize.minimize_scalar(lambda k: lens_gap(k)[0], bounds=(-0.3, 0.3), method="bounded",
                                 options={"xatol": 2e-3, "maxiter": 25})
    g1, m1 = lens_gap(float(r.x))
    # held out: interleaved frames (fit on even identified frames, test on odd)
    od = rec[1::2]
    rs_od = _stats(od, camera)
    rec_od = np.array([rs_od[n] for n in names])
    rep_od = [[f for f in rep[1::2]] for rep in reps]
    base_od = np.array([[_stats(r_, camera)[n] for n in names] for r_ in rep_od]).mean(0)
    m_od = np.array([[_stats(r_, camera)[n] for n in names] for r_ in _lens_proxy(rep_od, camera, target, float(r.x))]).mean(0)
    hb = float(np.mean(((rec_od - base_od) / u) ** 2))
    ha = float(np.mean(((rec_od - m_od) / u) ** 2))
    words = []
    for n, zz, a, b in zip(names, z0, recv, base):
        if n.startswith("rms"):
            words.append({"statistic": n, "recording": math.exp(a), "baseline": math.exp(b), "z": float(zz),
                          "words": f"per-frame {n[-1]} residual after the pose fit: {math.exp(a - b):.2g}x the prediction"})
        else:
            words.append({"statistic": n, "recording": float(a), "baseline": float(b), "z": float(zz),
                          "words": f"{n}: {a:.3g} against {b:.3g} predicted"})
    words.sort(key=lambda w: -abs(w["z"]))
    use_lens = (g0 - g1) >= 0.3 * (g0 - floor) and ha < hb and g0 > 2 * max(loo)
    # confounder outside the catalogue: wrong intrinsics. Many poses of a planar target pin the
    # focal length down (Zhang); refit f (principal point, no distortion) and f + k1, k2.
    say("check the intrinsics (confounder): refit the focal length over the identified frames")
    sel = rec[:: max(1, len(rec) // 15)]
    obj = [target.points()[f["ids"]].astype(np.float32) for f in sel]
    img = [f["xy"].astype(np.float32).reshape(-1, 1, 2) for f in sel]
    base_fl = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3)
    rms_k = float(np.sqrt(np.mean(np.concatenate([f["res"] for f in sel]) ** 2) * 2))
    rms_f, K_f, _, _, _ = cv2.calibrateCamera(obj, img, (camera.width, camera.height), camera.K.copy(), np.zeros(5),
                                              flags=base_fl | cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_K1
                                              | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_ASPECT_RATIO)
    rms_fd, K_fd, D_fd, _, _ = cv2.calibrateCamera(obj, img, (camera.width, camera.height), camera.K.copy(),
                                                   np.zeros(5), flags=base_fl)
    confounders = []
    if rms_f < 0.7 * rms_k and abs(K_f[0, 0] / camera.fx - 1) > 0.02:
        confounders.append(f"wrong intrinsics: the images fit a focal length of {K_f[0, 0]:.0f} px (CameraInfo "
                           f"{camera.fx:.0f} px), rms {rms_k:.2f} -> {rms_f:.2f} px; with the principal point and "
                           f"k1, k2 free: f {K_fd[0, 0]:.0f}, {K_fd[1, 1]:.0f} px, c ({K_fd[0, 2]:.0f}, {K_fd[1, 2]:.0f}), "
                           f"k1 {D_fd.ravel()[0]:.3f}, k2 {D_fd.ravel()[1]:.3f}, rms {rms_fd:.2f} px")
    from .verdict import decide, sentence
    verdict = decide(["lens_distortion"] if use_lens else [], hb, ha, 2 * max(loo), [])
    unexplained = verdict in ("unexplained", "partly explained")
    remaining = [dict(w, stage="per-frame residual") for w in words if abs(w["z"]) > 3]
    text = sentence(verdict, ["lens_distortion"] if use_lens else [], where=remaining, remaining=remaining)
    concl = [f"verdict: {text}",f"moving target: {len(rec)} frames with >= {MIN_IDS} identified circles; gray levels {levels[0]:.0f}/"
             f"{levels[1]:.0f}, noise {noise:.2f} gray (neighbour residual)",
             f"gap {g0:.3g} (floor {floor:.3g}); with lens_distortion k1 = {r.x:.4f}: {g1:.3g}; held out "
             f"(interleaved frames) {hb:.3g} -> {ha:.3g}"]
    concl += [f"  where: {w['words']} (z = {w['z']:.1f})" for w in words if abs(w["z"]) > 3]
    concl += [f"  confounder: {c}" for c in confounders]
    if unexplained:
        concl.append("unexplained: the residual stays above the floor. Outside the catalogue and likely here: motion "
                     "blur and rolling shutter of a hand-held consumer camera, H.264 compression, print/clipboard "
                     "flatness (target-model error)")
    return {"verdict": verdict, "verdict_text": text, "cannot_tell": [], "where": words,
            "effects": [{"name": "lens_distortion", "params": {"k1": float(r.x)}, "gap_before": g0,
                                         "gap_after": g1, "heldout_gap_before": hb, "heldout_gap_after": ha,
                                         "split": "interleaved identified frames (even fit, odd held out)"}],
            "diagnosis": ["lens_distortion"] if use_lens else [], "unexplained": bool(unexplained), "floor": floor,
            "not_identifiable": {n: "the target moves: whole-frame motion is the hand's" for n in
                                 ("sync_wobble", "slow_drift", "dropout", "vibration")} |
            {"line_jitter": "per-frame residual only (no repeatability of a stationary circle)"},
            "confounders": confounders, "n_frames_used": len(rec), "levels": levels, "noise_gray": noise, "conclusions": concl}
