"""The gap diagnosis's full test set (slow; run by hand, results in the issue note).

    .venv/bin/python test/gap/run_testset.py --frames 750 --out /tmp/gap_testset

One recording per centroid-moving effect and per fitted signal-stage effect (lowpass,
coherent_noise) (variants of test/gap/generator.py, at magnitudes the tool is not told),
the three pairs, and two clean recordings; each is
diagnosed in-process exactly as the CLI does, and the results are checked against the
truth: right effect first, nothing on clean, held-out gap reduced >= 50 % toward the
floor, fitted parameters vs truth.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, generate  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_analysis.gap.baseline import make_baseline  # noqa: E402
from vps_analysis.gap.diagnose import diagnose  # noqa: E402
from vps_analysis.gap.measure import measure  # noqa: E402
from vps_centroid.target import load_target  # noqa: E402

CASES = {
    "clean_a": {},
    "clean_b": {},
    "line_jitter": {"line_jitter": {"sigma_px": 0.045, "correlation_lines": 1.2}},
    "sync_wobble": {"sync_wobble": {"amplitude_x_px": 0.012, "amplitude_y_px": 0.006, "period_s": 7.0}},
    "slow_drift": {"slow_drift": {"amplitude_px": 0.05, "period_s": 23.0}},
    "dropout": {"dropout": {"offset_y_px": -0.8, "start_s": 19.0, "duration_s": 9.0}},
    "vibration": {"vibration": {"sigma_x_px": 0.012, "sigma_y_px": 0.008, "band_hz": (0.3, 2.0)}},
    "lens_distortion": {"lens_distortion": {"k1": 0.06, "k2": 0.3}},
    "pair_lj_sw": {"line_jitter": {"sigma_px": 0.04, "correlation_lines": 0.0},
                   "sync_wobble": {"amplitude_x_px": 0.01, "amplitude_y_px": 0.008, "period_s": 5.0}},
    "pair_drift_dropout": {"slow_drift": {"amplitude_px": 0.06, "period_s": 21.0},
                           "dropout": {"offset_y_px": -1.0, "start_s": 27.0, "duration_s": 8.0}},
    "pair_vib_lens": {"vibration": {"sigma_x_px": 0.01, "sigma_y_px": 0.01, "band_hz": (0.5, 3.0)},
                      "lens_distortion": {"k1": -0.08}},
    # signal stage: a 2nd-order Butterworth cable; a trapezoidal pulse train at another frequency and duty
    "lowpass": {"lowpass": {"cutoff_hz": 3.1e6, "order": 2}},
    "coherent_noise": {"coherent_noise": {"amplitude_mv": 12.0, "frequency_hz": 27371.0, "duty": 0.15,
                                          "rise_s": 0.25e-6}},
    "pair_lp_coh": {"lowpass": {"cutoff_hz": 2.0e6, "order": 2},
                    "coherent_noise": {"amplitude_mv": 25.0, "frequency_hz": 19433.0, "duty": 0.08,
                                       "rise_s": 0.15e-6}},
}


def jitter_equivalent(sigma, corr):
    if corr <= 0:
        return sigma
    k = np.exp(-0.5 * (np.arange(-int(4 * corr) - 1, int(4 * corr) + 2) / corr) ** 2)
    k /= math.sqrt(np.sum(k * k))
    ac = np.correlate(k, k, "full")
    return sigma * math.sqrt(ac.sum())


def compare(name, truth, fit):
    """(quantity, truth, fitted, ok) rows for one effect."""
    rows = []
    p = fit
    if name == "line_jitter":
        t = jitter_equivalent(truth["sigma_px"], truth.get("correlation_lines", 0.0))
        rows.append(("white-equivalent sigma px", t, p["white_equivalent_sigma_px"],
                     abs(p["white_equivalent_sigma_px"] / t - 1) <= 0.25))
    elif name == "sync_wobble":
        for ax in ("x", "y"):
            t = truth[f"amplitude_{ax}_px"]
            rows.append((f"amplitude {ax} px (fundamental)", t, p[f"amplitude_{ax}_px"],
                         abs(p[f"amplitude_{ax}_px"] / t - 1) <= 0.25))
        rows.append(("period s", truth["period_s"], p["period_s"], abs(p["period_s"] / truth["period_s"] - 1) <= 0.05))
    elif name == "slow_drift":
        t = truth["amplitude_px"]
        rows.append(("amplitude px (triangle peak)", t, p["amplitude_px"], abs(p["amplitude_px"] / t - 1) <= 0.25))
        rows.append(("period s", truth["period_s"], p["period_s"], abs(p["period_s"] / truth["period_s"] - 1) <= 0.05))
    elif name == "dropout":
        rows.append(("offset y px", truth["offset_y_px"], p["offset_y_px"],
                     abs(p["offset_y_px"] / truth["offset_y_px"] - 1) <= 0.25))
        rows.append(("start s", truth["start_s"], p["start_s"], abs(p["start_s"] - truth["start_s"]) <= 2))
        rows.append(("duration s", truth["duration_s"], p["duration_s"], abs(p["duration_s"] - truth["duration_s"]) <= 2))
    elif name == "vibration":
        for ax in ("x", "y"):
            t = truth[f"sigma_{ax}_px"]
            rows.append((f"sigma {ax} px", t, p[f"sigma_{ax}_px"], abs(p[f"sigma_{ax}_px"] / t - 1) <= 0.25))
    elif name == "lens_distortion":
        rows.append(("k1", truth.get("k1", 0.0), p["k1"], abs(p["k1"] - truth.get("k1", 0.0)) <= 0.03))
    elif name == "lowpass":
        t = truth["cutoff_hz"]
        # the generator's -3 dB point against the fitted filter's own (the catalogue's
        # cutoff_hz parameter is reported too: a first-order recursive filter's nominal f_c)
        rows.append(("-3 dB Hz", t, p["minus3db_hz"], abs(p["minus3db_hz"] / t - 1) <= 0.25))
    elif name == "coherent_noise":
        t = truth["amplitude_mv"]
        rows.append(("amplitude mV", t, p["amplitude_mv"], abs(p["amplitude_mv"] / t - 1) <= 0.25))
        rows.append(("frequency Hz", truth["frequency_hz"], p["frequency_hz"],
                     abs(p["frequency_hz"] / truth["frequency_hz"] - 1) <= 0.05))
        rows.append(("duty", truth["duty"], p["duty"], abs(p["duty"] / truth["duty"] - 1) <= 0.25))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=750)
    ap.add_argument("--replicas", type=int, default=5)
    ap.add_argument("--out", default="/tmp/gap_testset")
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tgt = load_target()
    results = {}
    for k, (case, effects) in enumerate(CASES.items()):
        if a.only and case not in a.only:
            continue
        path = out / f"{case}.mcap"
        t0 = time.time()
        generate(Spec(effects=effects, frames=a.frames, seed=100 + k), path)
        bag = open_bag(path)
        cam = bag.camera_info()
        first = [None]

        def frames(bag=bag, first=first):
            for fr in bag.images():
                if first[0] is None:
                    first[0] = fr.stamp_ns
                yield (fr.stamp_ns - first[0]) * 1e-9, fr.image
        rec = measure(frames(), tgt)
        bl = make_baseline(rec, cam, tgt)
        d = diagnose(rec, bl, cam, tgt, replicas=a.replicas, seed=7000 + 10 * k).to_dict()
        hb, ha, fl = d["heldout"]["gap_before"], d["heldout"]["gap_after"], d["heldout"]["floor"]
        red = (hb - ha) / (hb - fl) if hb > fl else float("nan")
        fits = {e["name"]: e["params"] for e in d["effects"]}
        params = []
        for name in effects:
            if name in fits:
                params += [(name,) + r for r in compare(name, effects[name], fits[name])]
        r = {"truth": list(effects), "verdict": d["verdict"], "verdict_text": d["verdict_text"],
             "cannot_tell": d["cannot_tell"], "diagnosis": d["diagnosis"], "unexplained": d["unexplained"],
             "gap": d["gap"], "gap_after": d["gap_after"], "floor": d["floor"], "heldout": d["heldout"],
             "heldout_reduction_toward_floor": red, "params": params, "runtime_s": time.time() - t0,
             "confounders": d["confounders"], "effects": d["effects"]}
        if not effects:
            r["pass_first"] = d["diagnosis"] == []
        else:
            r["pass_first"] = bool(d["diagnosis"]) and d["diagnosis"][0] in effects
            r["pass_all_named"] = set(effects) <= set(d["diagnosis"])
        results[case] = r
        print(f"{case:20s} truth={list(effects)} diag={d['diagnosis']} gap {d['gap']:.3g}->{d['gap_after']:.3g} "
              f"floor {d['floor']:.3g} heldout {hb:.3g}->{ha:.3g} red={red:.2f} verdict: {d['verdict_text'][:160]} "
              f"{time.time() - t0:.0f}s", flush=True)
        for p in params:
            print(f"    {p[0]:16s} {p[1]:30s} truth {p[2]:.4g} fit {p[3]:.4g} {'ok' if p[4] else 'MISS'}", flush=True)
        (out / "results.json").write_text(json.dumps(results, indent=1, default=str))


if __name__ == "__main__":
    main()
