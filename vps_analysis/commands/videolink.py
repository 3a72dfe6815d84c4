"""``vps_analysis videolink``: section 3.2.3 in simulation — centroid repeatability against
video-link noise (coherent 25 kHz square wave and a swept sawtooth, 15-150 mV), signal
amplitude (1.5 -> 0.6 Vpp) and cable length (0-700 ft, as a low-pass), beside the paper's
findings, and where the model departs from them.

The noise acts twice (:class:`vps_centroid.sim.effects.CoherentNoise`): added to the
picture, and on the horizontal sync edge, where it moves the digitizer's detected line start
by noise / slew and so shifts whole scan lines (150 mV: 1.1 px on the lines it hits).

Each point renders ``--frames`` images of a stationary 6 x 6 target (radius ``--radius``)
through the ``--base`` preset (default ``board_sync``, whose std matches the paper's
low-noise floor of about 0.02 px x, 0.01 px y) plus the link effect, with the same seed for every point
(common random numbers: the differences are the effect's, not the draws').
"""
from __future__ import annotations

import sys

import numpy as np

from vps_centroid.extract import ESTIMATORS

from ..cli import CliError, write_json

NAME = "videolink"
HELP = "video-link noise, amplitude and cable length vs repeatability (section 3.2.3, simulated)"

FT_M = 0.3048
PAPER = {
    "noise": "150 mV: about 0.05 px x, 0.03 px y; 15 mV: about 0.02 px x, 0.01 px y (both waveforms)",
    "amplitude": "1.5 -> 0.6 Vpp: change < 0.004 px in x and y",
    "cable": "0 -> 700 ft: change < 0.007 px in x and y",
}


def add_arguments(p) -> None:
    p.add_argument("--base", default="board_sync",
                   help="preset the link is added to (default board_sync: its 0.022 / 0.008 px is the "
                        "paper's 15 mV floor of about 0.02 / 0.01 px)")
    p.add_argument("--frames", type=int, default=150, help="images per point")
    p.add_argument("--radius", type=float, default=15.0)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--estimator", choices=ESTIMATORS, default="binary")
    p.add_argument("--noise-mv", default="15,30,60,100,150")
    p.add_argument("--amplitude-vpp", default="1.5,1.2,0.9,0.6")
    p.add_argument("--cable-ft", default="0,100,300,500,700")
    p.add_argument("--only", choices=("noise", "amplitude", "cable"), action="append",
                   help="run only these sweeps (repeatable)")
    p.add_argument("--plot", metavar="PNG")
    p.add_argument("--json", metavar="F")


def _floats(text, name):
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CliError(f"--{name} must be comma-separated numbers, got {text!r}") from None


def measure(extra, *, base: str, frames: int, radius: float, seed: int, estimator: str) -> tuple[float, float]:
    """(std x, std y) px, averaged over features, of a stationary run with ``extra`` effects."""
    from vps_centroid.sim.presets import preset_effects
    from vps_centroid.sim.scene import Scene
    from vps_centroid.sim.simulator import Simulator

    from ..series import series_from_simulation
    from ..stats import repeatability

    sim = Simulator(Scene.stationary(radius_px=radius), preset_effects(base) + tuple(extra), seed=seed)

    fs = series_from_simulation(sim, frames, estimator=estimator)
    rep = repeatability(fs.x, fs.y)
    return float(rep.std_x), float(rep.std_y)


def sweeps(args) -> dict:
    from vps_centroid.sim.effects import CoherentNoise, Gain, Lowpass

    kw = dict(base=args.base, frames=args.frames, radius=args.radius, seed=args.seed, estimator=args.estimator)
    which = args.only or ["noise", "amplitude", "cable"]
    plan = []
    if "noise" in which:
        for wf in ("square", "sawtooth_sweep"):
            for mv in _floats(args.noise_mv, "noise-mv"):
                plan.append(("noise", f"{wf} {mv:g} mV", mv, [CoherentNoise(amplitude_mv=mv, waveform=wf)], wf))
    if "amplitude" in which:
        for v in _floats(args.amplitude_vpp, "amplitude-vpp"):
            plan.append(("amplitude", f"{v:g} Vpp", v, [Gain(amplitude_vpp=v)], ""))
    if "cable" in which:
        for ft in _floats(args.cable_ft, "cable-ft"):
            fx = [Lowpass(cable_length_m=ft * FT_M)] if ft > 0 else []
            plan.append(("cable", f"{ft:g} ft", ft, fx, ""))
    out = {k: [] for k in which}
    for n, (sweep, label, value, fx, wf) in enumerate(plan):
        sx, sy = measure(fx, **kw)
        out[sweep].append({"label": label, "value": value, "waveform": wf, "std_x": sx, "std_y": sy})
        print(f"  [{n + 1}/{len(plan)}] {sweep}: {label}: std x {sx:.4f} px, std y {sy:.4f} px", file=sys.stderr)
    return out


def verdicts(res: dict, n_frames: int = 150) -> list[str]:
    """Our findings beside the paper's, with where the model departs."""
    lines = []
    if "noise" in res:
        for wf in ("square", "sawtooth_sweep"):
            rows = [r for r in res["noise"] if r["waveform"] == wf]
            if len(rows) < 2:
                continue
            lo, hi = min(rows, key=lambda r: r["value"]), max(rows, key=lambda r: r["value"])
            lines.append(f"noise ({wf}): {lo['label']}: x {lo['std_x']:.4f}, y {lo['std_y']:.4f} px; "
                         f"{hi['label']}: x {hi['std_x']:.4f}, y {hi['std_y']:.4f} px  [paper: {PAPER['noise']}]")
            dep = []
            if hi["value"] >= 100 and hi["std_x"] > 0.05 * 1.25:
                dep.append(f"x at {hi['label']} is {hi['std_x'] / 0.05:.2f}x the paper's 0.05 px")
            if hi["value"] >= 100 and hi["std_y"] > 0.03 * 1.25:
                dep.append(f"y at {hi['label']} is {hi['std_y'] / 0.03:.2f}x the paper's 0.03 px")
            if lo["value"] <= 20:
                for ax, ref in (("x", 0.02), ("y", 0.01)):
                    if not (ref / 1.5 <= lo[f"std_{ax}"] <= ref * 1.5):
                        dep.append(f"the {lo['label']} floor in {ax} ({lo[f'std_{ax}']:.4f} px vs the paper's "
                                   f"{ref}) is the base preset's jitter: the paper's link tests used another "
                                   "camera set-up")
            if hi["value"] >= 100 and hi["std_x"] < 0.05 / 1.25:
                dep.append(f"x at {hi['label']} is {hi['std_x'] / 0.05:.2f}x the paper's 0.05 px: the model's "
                           "x rise is the noise on the sync edge (line shift = noise / slew, RS-170 "
                           f"0.286 V in 140 ns: up to {_sync_shift_px(hi['value']):.2f} px on the lines it hits) "
                           "plus the noise on the circle edges; a sync separator that low-passes its input "
                           "(slower edge) or a clamp disturbed on the back porch would add more, not modelled")
            if hi["value"] >= 100 and hi["std_y"] < 0.03 / 1.25:
                dep.append(f"y at {hi['label']} is {hi['std_y'] / 0.03:.2f}x the paper's 0.03 px: in the model "
                           "only the noise on the circles' top and bottom edges moves y (the sync shifts "
                           "lines horizontally); the paper's y rise is not explained by it")
            lines.append("  departs: " + "; ".join(dep) if dep else "  agrees with the paper within 25 %")
    for sweep, limit in (("amplitude", 0.004), ("cable", 0.007)):
        rows = res.get(sweep) or []
        if len(rows) < 2:
            continue
        dx = max(r["std_x"] for r in rows) - min(r["std_x"] for r in rows)
        dy = max(r["std_y"] for r in rows) - min(r["std_y"] for r in rows)
        ok = dx < limit and dy < limit
        se = max(r["std_x"] for r in rows) / np.sqrt(2 * max(n_frames - 1, 1))
        lines.append(f"{sweep}: std changes by {dx:.4f} px in x, {dy:.4f} px in y over "
                     f"{rows[0]['label']} - {rows[-1]['label']}  [paper: {PAPER[sweep]}] -> "
                     f"{'agrees' if ok else 'departs'} (one std estimate from {n_frames} frames is itself "
                     f"uncertain by about {se:.4f} px, more with correlated jitter)")
    return lines


def _sync_shift_px(mv: float, width: int = 640) -> float:
    """Line shift (px) of ``mv`` mV on the sync edge with coherent_noise's defaults."""
    from vps_centroid.sim.effects import CoherentNoise, VideoTiming
    return CoherentNoise(amplitude_mv=mv).max_sync_shift_px(VideoTiming(), width)


def plot(res, path) -> None:
    from ..plotting import plt, save_figure
    keys = [k for k in ("noise", "amplitude", "cable") if res.get(k)]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.8), dpi=110, squeeze=False)
    xl = {"noise": "noise amplitude (mV p-p)", "amplitude": "video amplitude (V p-p)", "cable": "cable length (ft)"}
    for ax, k in zip(axes[0], keys):
        groups = {}
        for r in res[k]:
            groups.setdefault(r["waveform"], []).append(r)
        for wf, rows in groups.items():
            v = [r["value"] for r in rows]
            ax.plot(v, [r["std_x"] for r in rows], "o-", label=f"x {wf}".strip())
            ax.plot(v, [r["std_y"] for r in rows], "s--", label=f"y {wf}".strip())
        if k == "noise":
            ax.plot([15, 150], [0.02, 0.05], "k^", mfc="none", label="paper x")
            ax.plot([15, 150], [0.01, 0.03], "kv", mfc="none", label="paper y")
        ax.set_xlabel(xl[k])
        ax.set_ylabel("centroid std (px)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Section 3.2.3 in simulation: video link vs repeatability", fontsize=10)
    save_figure(fig, path)


def run(args) -> int:
    if args.frames < 3:
        raise CliError(f"--frames must be >= 3, got {args.frames}")
    res = sweeps(args)
    lines = [f"base preset {args.base}, {args.frames} frames per point, radius {args.radius:g} px, "
             f"{args.estimator} centroid"]
    for k, rows in res.items():
        for r in rows:
            lines.append(f"  {k:<9} {r['label']:<22} std x {r['std_x']:.4f} px   std y {r['std_y']:.4f} px")
    lines += verdicts(res, args.frames)
    if args.plot:
        plot(res, args.plot)
        lines.append(f"-> {args.plot}")
    write_json(args.json, {"results": res, "paper": PAPER, "findings": verdicts(res, args.frames),
                           "frames": args.frames, "base": args.base})
    if args.json != "-":
        print("\n".join(lines))
    return 0
