"""The presets against the ideal baseline, as a user runs them (slow; results committed).

    .venv/bin/python test/gap/run_presets.py --frames 1500 --out /tmp/gap_presets
    .venv/bin/python test/gap/run_presets.py --summary test/gap/presets_results_1500.json

For each of ``camera_sync``, ``board_sync`` and ``external_sync``: ``vps_analysis simulate
--preset P --frames N --seed S`` (the default scene: VGA, the packaged 6 x 6 target, circles of
15 px), then ``vps_analysis gap`` on it against the ideal baseline (the default), each a
subprocess exactly as typed. The result is scored against the preset's own chain (issue 18):
the preset's effects named and only those (``gray_noise`` is measured into the baseline, not
named), and every fitted period and amplitude within ``--tol`` (15 %) of the preset's value
(sync-wobble amplitudes as peaks; a preset's two vibrations combined in quadrature, as
``test/gap/matrix.py`` does). ``--profile DIR`` runs the gap under cProfile (one .prof per
preset). Prints one line per preset and writes ``OUT/results.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

import matrix  # noqa: E402

from vps_centroid.sim.presets import preset_effects  # noqa: E402

PRESETS = ("camera_sync", "board_sync", "external_sync")


def score(preset: str, res: dict, tol: float) -> dict:
    """Named vs the preset's own effects, and each fitted parameter against the preset's."""
    truth = matrix._truth_params({"kind": "preset_vs_ideal"}, list(preset_effects(preset)))
    expected = sorted(truth)
    diag = res["diagnosis"]
    fits = {e["name"]: e["params"] for e in res["effects"]}
    params = []
    for n in expected:
        if n in diag:
            params += matrix.compare(n, truth[n], fits[n], {"gen": "sim"}, tol_amp=tol, tol_period=tol)
    return {"expected": expected, "diagnosis": diag, "own_named_only": set(diag) == set(expected),
            "missing": sorted(set(expected) - set(diag)), "extra": sorted(set(diag) - set(expected)),
            "params": params, "params_ok": all(p["ok"] for p in params)}


def run(preset: str, frames: int, seed: int, out: Path, profile: Path | None, replicas: int) -> dict:
    py = sys.executable
    bag = out / f"{preset}_{frames}.mcap"
    sim_cmd = [py, "-m", "vps_analysis", "simulate", "--preset", preset, "--frames", str(frames), "--seed",
               str(seed), "--out", str(bag)]
    js = out / f"{preset}_{frames}.json"
    gap_cmd = ["-m", "vps_analysis", "gap", str(bag), "--replicas", str(replicas), "--json", str(js)]
    if profile is not None:
        profile.mkdir(parents=True, exist_ok=True)
        gap_cmd = ["-m", "cProfile", "-o", str(profile / f"{preset}_{frames}.prof")] + gap_cmd
    if bag.exists():
        bag.unlink()
    subprocess.run(sim_cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    load0 = os.getloadavg()[0]
    t0 = time.time()
    r = subprocess.run([py] + gap_cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.time() - t0
    if r.returncode != 0:
        return {"preset": preset, "error": r.stderr.strip().splitlines()[-1:], "commands": [sim_cmd, gap_cmd]}
    res = json.loads(js.read_text())
    disp = [" ".join(c[c.index("vps_analysis"):]) for c in (sim_cmd, gap_cmd)]
    return {"preset": preset, "frames": frames, "seed": seed, "commands": disp, "verdict": res["verdict"],
            "verdict_text": res["verdict_text"], "cli": r.stdout.strip().splitlines(), "gap": res["gap"],
            "gap_after": res["gap_after"], "heldout": res["heldout"], "effects": res["effects"],
            "wall_s": wall, "load_1min_before": load0, "load_1min_after": os.getloadavg()[0],
            **score(preset, res, TOL)}


TOL = 0.15


def line(r: dict) -> str:
    if "error" in r:
        return f"{r['preset']:14s} ERROR {r['error']}"
    bad = [f"{p['effect']}.{p['quantity']} {p['fit']:.4g} vs {p['truth']:.4g}" for p in r["params"] if not p["ok"]]
    return (f"{r['preset']:14s} {r['frames']}f -> {r['verdict']:16s} {r['diagnosis']} own-only={r['own_named_only']} "
            f"missing={r['missing']} extra={r['extra']} params {sum(p['ok'] for p in r['params'])}/{len(r['params'])}"
            f"{' MISS ' + '; '.join(bad) if bad else ''} ({r['wall_s']:.0f} s, load {r['load_1min_before']:.1f})")


def main(argv=None) -> int:
    global TOL
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--replicas", type=int, default=6, help="the gap's default")
    ap.add_argument("--only", nargs="*", choices=PRESETS)
    ap.add_argument("--tol", type=float, default=0.15)
    ap.add_argument("--out", default="/tmp/gap_presets")
    ap.add_argument("--profile", metavar="DIR")
    ap.add_argument("--summary", metavar="RESULTS", help="print the lines of a results file")
    a = ap.parse_args(argv)
    TOL = a.tol
    if a.summary:
        for r in json.loads(Path(a.summary).read_text())["results"]:
            print(line(r))
        return 0
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    js = out / "results.json"
    rows = json.loads(js.read_text())["results"] if js.exists() else []
    for p in a.only or PRESETS:
        r = run(p, a.frames, a.seed, out, Path(a.profile) if a.profile else None, a.replicas)
        rows = [x for x in rows if not (x["preset"] == p and x.get("frames") == a.frames)] + [r]
        js.write_text(json.dumps({"command": sys.argv, "results": rows}, indent=1, default=str))
        print(line(r), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
