"""The gap diagnosis's scene x effect matrix: generate recordings, diagnose each, score them.

    .venv/bin/python test/gap/matrix.py --sample 120 --seed 1 --out /tmp/gap_matrix      # a sample
    .venv/bin/python test/gap/matrix.py --full --out /tmp/gap_matrix_full                # everything
    .venv/bin/python test/gap/matrix.py --summary test/gap/matrix_results.json           # score a file

One script generates and runs. Scenes: target 3x3 / 6x6 / 10x8; circle radius 6-40 px;
320x240, VGA, 1080p; mono8 / mono16; levels normal (30 / 220), circles saturated (255), dark
circles on a bright plate, low contrast (20 gray levels); front-on / 35 deg tilt;
CameraInfo right (the camera model has distortion and says so) or claiming none (the true
lens has more: that is the ``lens_distortion`` effect). Chains: the ideal camera; each
preset as the recording's own chain, diagnosed against ``--baseline-preset`` of itself and
(at 1,500 frames) against the ideal baseline; every catalogue effect the gap fits alone at
three magnitudes; pairs. Recordings from the simulator (in-process, the CameraInfo is the
scene's camera model) and from the second generator ``test/gap/generator.py`` (its own
rendering and effect variants, written to MCAP and read back). Lengths 300-4,500 frames.

Each recording is diagnosed in-process exactly as the CLI does (``measure`` ->
``make_baseline`` -> ``diagnose``), its CLI lines (:func:`vps_analysis.commands.gap.cli_lines`),
JSON and report (gap.md / gap.html) are written and held to each other
(:func:`vps_analysis.gap.verdict.check_outputs`), and the result is scored against the truth:

- ``clean`` / ``own_preset``: a false claim is any effect named;
- ``single``: the right effect first; ``pair``: both named;
- ``preset_vs_ideal``: the preset's own effects named and only those;
- held-out fall toward the floor when the verdict is ``explained``;
- fitted parameters against the truth (25 %, periods 5 %; presets vs ideal 15 %).

Results are appended to ``OUT/results.jsonl`` as each recording finishes (a partial run is
usable); ``--summary`` prints the must-show numbers of a results file.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import platform
import random
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from vps_analysis.commands.gap import baseline_options, cli_lines  # noqa: E402
from vps_analysis.gap.baseline import make_baseline  # noqa: E402
from vps_analysis.gap.diagnose import diagnose  # noqa: E402
from vps_analysis.gap.measure import measure  # noqa: E402
from vps_analysis.gap.report import write_report  # noqa: E402
from vps_analysis.gap.verdict import check_outputs  # noqa: E402
from vps_centroid.geometry import Pose  # noqa: E402
from vps_centroid.sim.effects import make_effect  # noqa: E402
from vps_centroid.sim.presets import preset_effects  # noqa: E402
from vps_centroid.sim.scene import Scene, camera_for_radius  # noqa: E402
from vps_centroid.sim.simulator import Simulator  # noqa: E402
from vps_centroid.target import Target, load_target  # noqa: E402

TARGETS = {"3x3": (3, 3), "6x6": (6, 6), "10x8": (8, 10)}
RESOLUTIONS = {"320x240": (320, 240), "VGA": (640, 480), "1080p": (1920, 1080)}
LEVELS = {"normal": (30.0, 220.0), "saturated": (30.0, 255.0), "dark_on_bright": (220.0, 30.0),
          "low_contrast": (100.0, 120.0)}
#: the effects the gap fits, at three magnitudes (about the detection limit, 3x, 10x);
#: ``gain`` (not identifiable: the baseline uses the measured levels) and ``gray_noise``
#: (measured into the baseline) are not fitted, so not in the matrix
MAGNITUDES = {
    "line_jitter": [{"sigma_px": s} for s in (0.012, 0.035, 0.12)],
    "sync_wobble": [{"amplitude_x_px": a, "amplitude_y_px": 0.7 * a} for a in (0.003, 0.01, 0.03)],
    "slow_drift": [{"amplitude_px": a} for a in (0.006, 0.02, 0.06)],
    "dropout": [{"offset_y_px": o} for o in (-0.03, -0.1, -0.3)],
    "vibration": [{"sigma_x_px": s, "sigma_y_px": s} for s in (0.002, 0.006, 0.02)],
    "lens_distortion": [{"k1": k} for k in (0.01, 0.03, 0.1)],
    # the cut-offs at VGA; at another width the same fraction of its pixel rate (LOWPASS_PER_PIXEL_RATE)
    "lowpass": [{"cutoff_hz": c} for c in (6e6, 3e6, 1.5e6)],
    "coherent_noise": [{"amplitude_mv": a, "frequency_hz": 25013.0, "duty": 0.1} for a in (3.0, 10.0, 30.0)],
}
SIGNAL = ("lowpass", "coherent_noise")
#: a cable's cut-off is seen against the pixel rate (its blur in px is ~ f_pixel / (2 pi f_c)):
#: 6 MHz is half VGA's 12.15 MHz pixel rate but above 320 px's 3.04 MHz Nyquist frequency, so
#: the matrix's lowpass magnitudes are fractions of the recording's pixel rate (RS-170 active
#: line, 52.6556 us), the MAGNITUDES values at 640 px: 3 / 1.5 / 0.75 MHz at 320 px
LOWPASS_PER_PIXEL_RATE = True
VGA_WIDTH = 640
PRESETS = ("camera_sync", "board_sync", "external_sync")
PAIRS = [("line_jitter", "sync_wobble"), ("slow_drift", "dropout"), ("vibration", "lens_distortion"),
         ("line_jitter", "vibration"), ("sync_wobble", "lowpass"), ("coherent_noise", "lowpass"),
         ("line_jitter", "lens_distortion"), ("dropout", "sync_wobble")]


def _target(name: str, polarity: str) -> Target:
    rows, cols = TARGETS[name]
    if name == "6x6" and polarity == "bright":
        return load_target()
    return Target.from_dict({"rows": rows, "cols": cols, "pitch": 0.02, "radius": 0.005, "polarity": polarity})


def _max_radius(tgt: Target, w: int, h: int, tilt: float) -> float:
    """Largest circle radius (px) whose grid fits the image with margins."""
    k = tgt.pitch_m / tgt.radius_m
    ex = (tgt.cols - 1) * k + 2 + 6.0 / 15
    ey = (tgt.rows - 1) * k + 2 + 6.0 / 15
    return 0.8 * min(w / ex / max(math.cos(math.radians(tilt)), 0.5), h / ey)


def _effect_params(name: str, mag: dict, rng: random.Random, T: float) -> dict:
    p = dict(mag)
    if name == "sync_wobble":
        p["period_s"] = rng.choice([2.0, 3.3, 5.0, 8.0])
        p.setdefault("amplitude_kind", "peak")
    elif name == "slow_drift":
        p["period_s"] = round(rng.uniform(0.45, 0.7) * T, 1)
    elif name == "dropout":
        p["duration_s"] = round(rng.uniform(0.15, 0.3) * T, 1)
        p["start_s"] = round(rng.uniform(0.2, 0.8) * (T - p["duration_s"]), 1)
    elif name == "vibration":
        p["correlation_time_s"] = rng.choice([0.0, 0.2])
    return p


def _gen2_params(name: str, p: dict) -> dict:
    """The second generator's variant of an effect with catalogue parameters ``p``."""
    q = dict(p)
    if name == "line_jitter":
        q.setdefault("correlation_lines", 0.0)
    elif name == "vibration":
        q.pop("correlation_time_s", None)
        q["band_hz"] = (0.3, 3.0)
    elif name == "lens_distortion":
        q.setdefault("k2", 0.0)
    elif name == "lowpass":
        q["order"] = 2
    elif name == "sync_wobble":
        q.pop("amplitude_kind", None)
    return q


def plan(sample: int | None, seed: int) -> list[dict]:
    """The recordings to run: every combination (``sample`` None) or a random sample of them,
    stratified so each kind appears (mostly 300-1,500 frames)."""
    rng = random.Random(seed)
    specs = []

    def scene(gen, long=False):
        while True:
            s = {"gen": gen, "target": rng.choice(list(TARGETS)) if gen == "sim" else "6x6",
                 "res": rng.choices(list(RESOLUTIONS), weights=[3, 6, 1])[0],
                 "encoding": rng.choice(["mono8", "mono16"]) if gen == "sim" else "mono8",
                 "levels": rng.choice(list(LEVELS)) if gen == "sim" else rng.choice(["normal", "saturated",
                                                                                     "low_contrast"]),
                 "tilt_deg": rng.choice([0.0, 35.0]) if gen == "sim" else 0.0,
                 "camera_info": rng.choice(["right", "no_distortion"]) if gen == "sim" else "no_distortion",
                 "frames": rng.choices([300, 750, 1500, 3000, 4500], weights=[6, 4, 2, 0.5, 0.25])[0]
                 if not long else 1500}
            pol = "dark" if s["levels"] == "dark_on_bright" else "bright"
            w, h = RESOLUTIONS[s["res"]]
            rmax = min(40.0, _max_radius(_target(s["target"], pol), w, h, s["tilt_deg"]))
            if rmax >= 6.0:
                s["radius_px"] = round(math.exp(rng.uniform(math.log(6.0), math.log(rmax))), 1)
                s["seed"] = rng.randrange(1_000_000)
                return s

    kinds = []
    kinds += [("clean", None)] * 3
    kinds += [("own_preset", p) for p in PRESETS]
    kinds += [("single", (n, m)) for n in MAGNITUDES for m in range(3)]
    kinds += [("pair", pr) for pr in PAIRS]
    if sample is None:
        reps = 3
        for gen, (kind, what) in itertools.product(("sim", "gen2"), kinds * reps):
            if gen == "gen2" and kind == "own_preset":
                continue
            specs.append({"kind": kind, "what": what, **scene(gen)})
        for p in PRESETS:
            for sd in (11, 12, 13):
                specs.append({"kind": "preset_vs_ideal", "what": p, **scene("sim", long=True), "seed": sd,
                              "target": "6x6", "res": "VGA", "encoding": "mono8", "levels": "normal",
                              "tilt_deg": 0.0, "camera_info": "no_distortion", "radius_px": 15.0})
    else:
        pool = [(g, k) for g in ("sim", "gen2") for k in kinds if not (g == "gen2" and k[0] == "own_preset")]
        for i in range(sample):
            gen, (kind, what) = pool[i % len(pool)] if i < len(pool) else rng.choice(pool)
            specs.append({"kind": kind, "what": what, **scene(gen)})
        rng.shuffle(specs)
    for k, s in enumerate(specs):
        s["id"] = k
        T = s["frames"] / 15.0
        if s["kind"] in ("single", "pair"):
            names = [s["what"][0]] if s["kind"] == "single" else list(s["what"])
            mags = [s["what"][1]] if s["kind"] == "single" else [rng.choice([1, 2]) for _ in names]
            s["effects"] = {n: _effect_params(n, MAGNITUDES[n][m], rng, T) for n, m in zip(names, mags)}
            s["magnitude"] = mags
            if "slow_drift" in names and s["frames"] < 1500:
                s["frames"] = 1500                      # a drift's period needs a recording of minutes
                for n in names:
                    s["effects"][n] = _effect_params(n, MAGNITUDES[n][mags[names.index(n)]], rng, 100.0)
            if "lens_distortion" in names:
                s["camera_info"] = "no_distortion"
        else:
            s["effects"] = {}
        if s["gen"] == "gen2" and any(n in s["effects"] for n in SIGNAL) and s["res"] == "1080p":
            s["res"] = "VGA"                            # RS-170 line timing: VGA-like widths
        if LOWPASS_PER_PIXEL_RATE and "lowpass" in s["effects"]:
            # the same blur in px at every width: cut-off x width / 640 (no random draw)
            s["effects"]["lowpass"]["cutoff_hz"] *= RESOLUTIONS[s["res"]][0] / VGA_WIDTH
    return specs


def _sim_recording(s: dict):
    """(frames iterator, camera, target, polarity, truth effects) of a simulator recording."""
    pol = "dark" if s["levels"] == "dark_on_bright" else "bright"
    tgt = _target(s["target"], pol)
    w, h = RESOLUTIONS[s["res"]]
    cam = camera_for_radius(s["radius_px"], tgt, width=w, height=h, distance_m=0.5)
    if s["camera_info"] == "right":
        cam = replace(cam, dist=(-0.08, 0.02, 0.0, 0.0, 0.0))
    rng = np.random.default_rng(s["seed"])
    off = rng.uniform(-0.5, 0.5, 2) * 0.5 / cam.fx
    pose = Pose.facing(0.5, tilt_deg=s["tilt_deg"], tilt_axis=(0.0, 1.0, 0.0), offset_m=(off[0], off[1]))
    plate, circle = LEVELS[s["levels"]]
    sc = Scene(cam, tgt, (pose,), fps=15.0, plate_level=plate, circle_level=circle,
               dtype=np.uint8 if s["encoding"] == "mono8" else np.uint16)
    if s["kind"] in ("own_preset", "preset_vs_ideal"):
        fx = list(preset_effects(s["what"]))
    else:
        fx = [make_effect("gray_noise", sigma_gray=0.9, slope_per_gray=-0.002, reference_gray=128.0)]
        fx += [make_effect(n, **p) for n, p in s["effects"].items()]
    sim = Simulator(sc, fx, seed=s["seed"])
    return ((f.stamp_s, f.image) for f in sim.run(s["frames"])), cam, tgt, pol, fx


def _gen2_recording(s: dict, tmp: Path):
    from generator import Spec, generate

    from vps_analysis.bag import open_bag
    plate, circle = LEVELS[s["levels"]]
    if s["levels"] == "saturated":
        circle = 280.0                                   # beyond full scale: clipped as a camera does
    w, h = RESOLUTIONS[s["res"]]
    eff = {n: _gen2_params(n, p) for n, p in s["effects"].items()}
    path = tmp / f"m{s['id']}.mcap"
    generate(Spec(effects=eff, frames=s["frames"], radius_px=s["radius_px"], width=w, height=h, plate=plate,
                  circle=circle, seed=s["seed"] % 100000,
                  offset_px=tuple(np.random.default_rng(s["seed"]).uniform(-0.5, 0.5, 2))), path)
    bag = open_bag(path)

    def frames():
        first = None
        for fr in bag.images():
            first = fr.stamp_ns if first is None else first
            yield (fr.stamp_ns - first) * 1e-9, fr.image
    return frames(), bag.camera_info(), load_target(), "bright", None


def _truth_params(s: dict, fx) -> dict:
    """name -> catalogue parameters to compare (peak amplitudes; presets' combined)."""
    if s["kind"] == "preset_vs_ideal":
        out: dict = {}
        for e in fx:
            d = e.to_dict()
            d.pop("name", None)
            if e.name == "gray_noise":
                continue
            if e.name == "sync_wobble":
                ax, ay = e.peak_px
                d.update(amplitude_x_px=ax, amplitude_y_px=ay, amplitude_kind="peak")
            if e.name == "vibration" and "vibration" in out:
                v = out["vibration"]
                for k in ("sigma_x_px", "sigma_y_px"):
                    v[k] = math.hypot(v[k], d[k])
                continue
            out[e.name] = d
        return out
    return {n: dict(p) for n, p in s["effects"].items()}


#: (truth key, fitted key, tolerance kind) per effect
COMPARE = {
    "line_jitter": [("sigma_px", "white_equivalent_sigma_px", "amp")],
    "sync_wobble": [("amplitude_x_px", "amplitude_x_px", "amp"), ("amplitude_y_px", "amplitude_y_px", "amp"),
                    ("period_s", "period_s", "period")],
    "slow_drift": [("amplitude_px", "amplitude_px", "amp"), ("period_s", "period_s", "period")],
    "dropout": [("offset_y_px", "offset_y_px", "amp"), ("start_s", "start_s", "time"),
                ("duration_s", "duration_s", "time")],
    "vibration": [("sigma_x_px", "sigma_x_px", "amp"), ("sigma_y_px", "sigma_y_px", "amp")],
    "lens_distortion": [("k1", "k1", "k1")],
    "lowpass": [("cutoff_hz", "cutoff_hz", "amp")],
    "coherent_noise": [("amplitude_mv", "amplitude_mv", "amp"), ("frequency_hz", "frequency_hz", "period")],
}


def compare(name: str, truth: dict, fit: dict, s: dict, tol_amp=0.25, tol_period=0.05) -> list:
    rows = []
    for tk, fk, kind in COMPARE.get(name, []):
        if tk not in truth or fk not in fit:
            continue
        t, f = float(truth[tk]), float(fit[fk])
        if name == "sync_wobble" and truth.get("amplitude_kind") == "peak_to_peak" and kind == "amp":
            t *= 0.5
        if name == "lowpass" and s["gen"] == "gen2":
            tk, fk, f = "-3 dB", "minus3db_hz", float(fit["minus3db_hz"])
        if kind == "amp" and t == 0.0:
            continue                                    # an axis the truth does not move
        if kind == "amp":
            ok = abs(f / t - 1) <= tol_amp
        elif kind == "period":
            ok = abs(f / t - 1) <= tol_period
        elif kind == "time":
            ok = abs(f - t) <= 2.0
        else:
            ok = abs(f - t) <= 0.03
        rows.append({"effect": name, "quantity": tk, "truth": t, "fit": f, "ok": bool(ok)})
    return rows


def run_one(s: dict, out: Path, replicas: int) -> dict:
    t0 = time.time()
    c0 = time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        if s["gen"] == "sim":
            frames, cam, tgt, pol, fx = _sim_recording(s)
        else:
            frames, cam, tgt, pol, fx = _gen2_recording(s, Path(tmp))
        rec = measure(frames, tgt, polarity=pol)
    t_meas = time.time() - t0
    bopt = baseline_options(s["what"], None) if s["kind"] == "own_preset" else {}
    bl = make_baseline(rec, cam, tgt, **bopt)
    d = diagnose(rec, bl, cam, tgt, replicas=replicas, seed=7000 + s["id"])
    res = d.to_dict()
    res["n_frames"] = rec.n_frames
    rep_dir = out / "reports" / f"m{s['id']:04d}"
    write_report(res, d.stats, rep_dir, fps=rec.fps)
    lines = cli_lines(d, res)
    problems = check_outputs("\n".join(lines), res, (rep_dir / "gap.md").read_text(),
                             (rep_dir / "gap.html").read_text())
    truth = _truth_params(s, fx if s["gen"] == "sim" else None)
    expected = sorted(truth)
    diag = res["diagnosis"]
    fits = {e["name"]: e["params"] for e in res["effects"]}
    tol = 0.15 if s["kind"] == "preset_vs_ideal" else 0.25
    params = []
    for n in expected:
        if n in diag:
            params += compare(n, truth[n], fits[n], s, tol_amp=tol, tol_period=0.05 if tol == 0.25 else 0.15)
    h = res["heldout"]
    fall = (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"]) if h["gap_before"] > h["floor"] \
        else float("nan")
    r = {"spec": s, "verdict": res["verdict"], "verdict_text": res["verdict_text"], "diagnosis": diag,
         "expected": expected, "gap": res["gap"], "gap_after": res["gap_after"], "floor": res["floor"],
         "heldout": h, "heldout_fall_toward_floor": fall, "params": params, "consistency_problems": problems,
         "cannot_tell": res["cannot_tell"], "runtime_s": time.time() - t0, "measure_s": t_meas,
         "cpu_s": time.process_time() - c0, "load_1min": __import__("os").getloadavg()[0]}
    if s["kind"] in ("clean", "own_preset"):
        r["false_claim"] = bool(diag)
    elif s["kind"] == "single":
        r["right_first"] = bool(diag) and diag[0] == expected[0]
    elif s["kind"] == "pair":
        r["both_named"] = set(expected) <= set(diag)
    else:
        r["own_named_only"] = set(diag) == set(expected)
    return r


def _median(v) -> float:
    v = [float(x) for x in v if x is not None and math.isfinite(float(x))]
    return float(np.median(v)) if v else float("nan")


def summary(rows: list[dict]) -> dict:
    def frac(key, sel=lambda r: True):
        v = [r[key] for r in rows if key in r and sel(r)]
        return {"n": len(v), "fraction": (sum(v) / len(v)) if v else None}
    expl = [r for r in rows if r["verdict"] == "explained" and r["spec"]["kind"] in ("single", "pair")
            and math.isfinite(r.get("heldout_fall_toward_floor", float("nan")))]
    pr = [p for r in rows for p in r["params"]]
    ok = [r for r in rows if r["verdict"] != "error"]
    vga = [r for r in ok if r["spec"]["res"] == "VGA" and r["spec"]["frames"] == 1500]
    return {"recordings": len(rows),
            "false_claims_clean_own_preset": frac("false_claim"),
            "single_right_first_all_magnitudes": frac("right_first"),
            "single_right_first_magnitude_ge_3x": frac("right_first", lambda r: r["spec"]["magnitude"][0] >= 1),
            "pairs_both_named": frac("both_named"),
            "presets_vs_ideal_own_only": frac("own_named_only"),
            "explained_heldout_fall_ge_90pct": {"n": len(expl), "fraction": (sum(r["heldout_fall_toward_floor"] >= 0.9
                                                                                 for r in expl) / len(expl))
                                                if expl else None},
            "params_within_tolerance": {"n": len(pr), "fraction": (sum(p["ok"] for p in pr) / len(pr)) if pr else None},
            "consistency_ok": {"n": len(rows), "fraction": (sum(not r["consistency_problems"] for r in rows) / len(rows))
                               if rows else None},
            "verdicts": {v: sum(r["verdict"] == v for r in rows) for v in sorted({r["verdict"] for r in rows})},
            "errors": sum(r["verdict"] == "error" for r in rows),
            "consistency_ok_diagnosed": {"n": len(ok), "fraction": (sum(not r["consistency_problems"] for r in ok)
                                                                     / len(ok)) if ok else None},
            "median_runtime_s_vga_1500": _median([r["runtime_s"] for r in vga]),
            "median_cpu_s_vga_1500": _median([r.get("cpu_s", float("nan")) for r in vga]),
            "n_vga_1500": len(vga),
            "runtime_s_and_cpu_s_and_load": [(r["spec"]["id"], r["spec"]["frames"], r["spec"]["res"],
                                              r["runtime_s"], r.get("cpu_s"), r.get("load_1min")) for r in rows]}


#: the magnitude of each effect a power curve is drawn against (the parameter varied)
MAG_KEY = {"line_jitter": "sigma_px", "sync_wobble": "amplitude_x_px", "slow_drift": "amplitude_px",
           "dropout": "offset_y_px", "vibration": "sigma_x_px", "lens_distortion": "k1", "lowpass": "cutoff_hz",
           "coherent_noise": "amplitude_mv"}


def limits(rows: list[dict], plot: Path | None = None) -> dict:
    """Per effect and magnitude: the fraction of single-effect recordings naming it; the
    detection limit is the smallest magnitude named in >= 90 % (None: none reached)."""
    out = {}
    for name in MAGNITUDES:
        pts = {}
        for r in rows:
            s = r["spec"]
            if s["kind"] != "single" or s["what"][0] != name or r.get("verdict") == "error":
                continue
            m = abs(float(MAGNITUDES[name][s["magnitude"][0]][MAG_KEY[name]]))
            pts.setdefault(m, []).append(name in r["diagnosis"])
        curve = sorted((m, sum(v) / len(v), len(v)) for m, v in pts.items())
        if name == "lowpass":                          # a lower cut-off is a stronger effect
            curve = curve[::-1]
        lim = next((m for m, f, _ in curve if f >= 0.9), None)
        out[name] = {"parameter": MAG_KEY[name], "curve": [{"magnitude": m, "named": f, "n": n} for m, f, n in curve],
                     "detection_limit": lim}
    if plot is not None and any(v["curve"] for v in out.values()):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        names = [n for n in out if out[n]["curve"]]
        fig, axs = plt.subplots(2, (len(names) + 1) // 2, figsize=(3.2 * ((len(names) + 1) // 2), 6), squeeze=False)
        for ax, n in zip(axs.ravel(), names):
            c = out[n]["curve"]
            ax.plot([p["magnitude"] for p in c], [p["named"] for p in c], "o-")
            for p in c:
                ax.annotate(f"n={p['n']}", (p["magnitude"], p["named"]), fontsize=7, xytext=(3, -10),
                            textcoords="offset points")
            ax.axhline(0.9, color="gray", ls="--", lw=0.8)
            ax.set_xscale("log")
            ax.set_ylim(-0.05, 1.05)
            ax.set_title(n, fontsize=9)
            ax.set_xlabel(out[n]["parameter"], fontsize=8)
            ax.set_ylabel("fraction named", fontsize=8)
        for ax in axs.ravel()[len(names):]:
            ax.set_visible(False)
        fig.suptitle("Power curves: single-effect recordings of the matrix naming the effect")
        fig.tight_layout()
        fig.savefig(plot, dpi=100)
        plt.close(fig)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, help="a random, stratified sample of this many recordings")
    ap.add_argument("--full", action="store_true", help="every combination (3 repeats each; hours)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--replicas", type=int, default=4)
    ap.add_argument("--out", default="/tmp/gap_matrix")
    ap.add_argument("--only-kind", nargs="*", help="run only these kinds (clean, own_preset, single, pair, "
                                                   "preset_vs_ideal)")
    ap.add_argument("--max-frames", type=int, help="skip recordings longer than this")
    ap.add_argument("--skip-res", nargs="*", default=[], help="skip these resolutions (e.g. 1080p)")
    ap.add_argument("--summary", metavar="RESULTS", help="print the must-show numbers of a results file")
    ap.add_argument("--limit", type=int, help="stop after this many recordings")
    ap.add_argument("--plot", metavar="PNG", help="with --summary: the power curves")
    ap.add_argument("--write-limits", action="store_true", help="with --summary: write the detection limits "
                    "of these rows into vps_analysis/gap/limits.py (what gap --help prints)")
    ap.add_argument("--short-first", action="store_true", help="run the shortest recordings first (useful "
                    "partial results on a loaded machine)")
    ap.add_argument("--ids", nargs="+", type=int, metavar="N", help="run only these spec ids of the plan (the "
                    "plan itself is unchanged: re-running a row of a results file)")
    a = ap.parse_args(argv)
    if a.summary:
        p = Path(a.summary)
        rows = ([json.loads(ln) for ln in p.read_text().splitlines() if ln.strip()] if p.suffix == ".jsonl"
                else json.loads(p.read_text())["results"])
        out = summary(rows)
        out["detection_limits"] = limits(rows, Path(a.plot) if a.plot else None)
        print(json.dumps(out, indent=1))
        if a.write_limits:
            from vps_analysis.gap import limits as lim
            cmd = (json.loads(p.read_text()).get("command", "") if p.suffix == ".json" else "") or \
                "test/gap/matrix.py"
            cmd = cmd.split(" (")[0].replace(".venv/bin/python ", "")
            cmd = " ".join(w for w in cmd.split() if not w.startswith("/") and w != "--out")
            print(f"wrote {lim.write(lim.table(out['detection_limits']), lim.source_text(rows, cmd))}",
                  file=sys.stderr)
        return 0
    if not (a.sample or a.full):
        ap.error("give --sample N or --full")
    specs = plan(None if a.full else a.sample, a.seed)
    if a.ids:
        unknown = sorted(set(a.ids) - {s["id"] for s in specs})
        if unknown:
            ap.error(f"no spec ids {unknown} in this plan (0-{len(specs) - 1})")
        order = {i: k for k, i in enumerate(a.ids)}
        specs = sorted((s for s in specs if s["id"] in order), key=lambda s: order[s["id"]])
    if a.only_kind:
        specs = [s for s in specs if s["kind"] in a.only_kind]
    if a.max_frames:
        specs = [s for s in specs if s["frames"] <= a.max_frames]
    specs = [s for s in specs if s["res"] not in a.skip_res]
    if a.short_first:
        specs.sort(key=lambda s: (s["frames"] * RESOLUTIONS[s["res"]][0] * RESOLUTIONS[s["res"]][1], s["id"]))
    if a.limit:
        specs = specs[:a.limit]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.json").write_text(json.dumps({"argv": sys.argv, "python": platform.python_version(),
                                                  "n_planned": len(specs)}, indent=1))
    done = set()
    jl = out / "results.jsonl"
    if jl.exists():
        done = {json.loads(ln)["spec"]["id"] for ln in jl.read_text().splitlines() if ln.strip()}
    for s in specs:
        if s["id"] in done:
            continue
        try:
            r = run_one(s, out, a.replicas)
        except Exception as exc:                         # a recording that breaks the tool is a result
            r = {"spec": s, "error": f"{type(exc).__name__}: {exc}", "verdict": "error", "diagnosis": [],
                 "params": [], "consistency_problems": ["error"], "runtime_s": float("nan")}
        with jl.open("a") as f:
            f.write(json.dumps(r, default=str) + "\n")
        print(f"m{s['id']:04d} {s['kind']:15s} {s['gen']:4s} {str(s['what']):32s} {s['frames']:5d}f {s['res']:7s} "
              f"{s['levels']:14s} -> {r['verdict']:16s} {r['diagnosis']} {r['runtime_s']:.0f}s "
              f"{'' if not r['consistency_problems'] else 'INCONSISTENT ' + str(r['consistency_problems'])[:200]}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
