"""``vps_analysis videolink``: section 3.2.3 in simulation — centroid repeatability against
video-link noise (coherent 25 kHz square wave and a swept sawtooth, 15-150 mV), signal
amplitude (1.5 -> 0.6 Vpp) and cable length (0-700 ft, as a low-pass), beside the paper's
findings, and where the model departs from them.

The chain (every effect acts where it physically acts, nothing on the centroids):

* scene, section 3.2.3.1's "black and white CCD camera on a target consisting of a set of
  white-on-black dots": the 6 x 6 target, dots of ``--radius`` 15 px at gray 220 on a black
  plate at 30, through optics with a Gaussian PSF of ``--blur-px`` 0.8 px (a well-focused
  lens and CCD; the paper's own camera is not described). The blur matters: the picture part
  of the noise moves an edge by (gray offset) / (edge gradient), and a blurred edge's gradient
  is 2-3x lower than a sharp area-sampled one's.
* ``--base`` preset ``board_sync`` for the jitter floor (0 mV: 0.0206 / 0.0110 px with the
  blur), plus the link effect, with the same seeds for every point (common random numbers).
* the noise (:class:`vps_centroid.sim.effects.CoherentNoise`) is added to the picture, and
  disturbs the digitizer's horizontal sync: the sync separator's input low-pass
  (``--sync-filter-mhz`` 1 MHz) makes the 140 ns RS-170 edge a 377 ns one at the slicer, so
  noise n on it moves a line start by n / slew (150 mV: 3.0 px on a hit edge); the
  digitizer's line-lock PLL (``--pll-lines`` 5, a first-order loop) follows those errors
  with a 5-line time constant, so the line shifts are smooth (at most about 0.8 px at 150 mV) and
  scale with the amplitude, instead of one line in ten jumping.
* the sawtooth sweeps 100 kHz - 10 MHz logarithmically (``--sweep log``; equal time per
  decade, as a two-decade sweep generator does; linear: 90 % of the time above 1 MHz,
  where the 377 ns edge averages the short ramps away).

Measured (``vps_analysis videolink --repeats 3``: 150 frames x seeds 3-5 per point, binary
centroid, mean over the seeds; the seed-to-seed std is 0.001-0.004 px, largest at 150 mV
in x, where the wave's random phase against the line rate decides which lines are hit)::

    std x / y px     15 mV           30 mV           60 mV           100 mV          150 mV
    square           0.0234/0.0127   0.0262/0.0157   0.0324/0.0208   0.0407/0.0253   0.0493/0.0308
    sawtooth (log)   0.0221/0.0118   0.0249/0.0134   0.0312/0.0164   0.0423/0.0201   0.0578/0.0235
    paper            ~0.02/~0.01                                                     ~0.05/~0.03
    amplitude 1.5 / 1.2 / 0.9 / 0.6 Vpp: x 0.0206 0.0208 0.0212 0.0224, y 0.0110 0.0112 0.0115 0.0123
        -> change 0.0017 / 0.0013 px (paper < 0.004)
    cable 0 / 100 / 300 / 500 / 700 ft: x 0.0206 0.0207 0.0214 0.0230 0.0229,
        y 0.0110 0.0110 0.0109 0.0102 0.0086 -> change 0.0023 / 0.0025 px (paper < 0.007)

How the 150 mV square-wave numbers depend on the choices (same runs; 15 mV in brackets):
blur 0.6 / 1.0 px: x 0.0506 / 0.0487, y 0.0263 / 0.0342 (y is the blur's); PLL 3 / 10
lines: x 0.0511 / 0.0409, y 0.0313 / 0.0285 (15 mV x 0.0244 / 0.0226); sync filter 0.7 /
1.5 MHz: x 0.0560 / 0.0425 (x is the edge's); without the PLL (every line restarts on its own
edge) the 3 px jumps make ragged blobs that no circle's shape test passes at 150 mV, and 15 mV
rises to 0.0273 / 0.0156. The model before these three (sharp dots, bare 140 ns edge, no PLL,
linear sweep): square 15 mV 0.0242 / 0.0120, 150 mV 0.0333 / 0.0156; sweep 0.0224 / 0.0095,
0.0307 / 0.0179. The picture part alone (no sync coupling, blur 0.8): square 150 mV 0.0260 /
0.0229, sweep 0.0256 / 0.0179: y is almost all picture, x mostly sync. The dot size matters
as much (2 seeds): radius 10 px 15 mV 0.0271 / 0.0140, 150 mV 0.0587 / 0.0429; radius 25 px
0.0183 / 0.0072, 0.0381 / 0.0192 (the paper does not give its noise-test dots' size; 15 px is
the radius the presets were tuned at).

Where the model departs from the paper:

* 15 mV sits 17 % (x) and 27 % (y) above the paper's 0.02 / 0.01 (square; sweep 11 % / 18 %):
  the floor itself is 0.0206 / 0.0110, and a small disturbance moves a binary centroid by
  whole-pixel flips whose std grows as about the square root of the amplitude, so the model's
  curve flattens later than "leveling out at 15 mV".
* the sweep's 150 mV x is 1.16x and y 0.78x the paper's (the paper: "similar for both").
* the paper does not say how its noise-test digitizer took its sync, how sharp its camera
  was, how large its dots were, or how its sawtooth swept: the blur, sync filter, PLL and
  sweep law above are choices that fit it, each physical and each in a usual range, not
  measurements. ``board_sync`` (the digitizer drives the camera) supplies only the floor;
  the sync coupling assumes the digitizer locks to the incoming video, as with camera sync.
* no clamp (back-porch DC restoration) disturbance and no vertical-sync disturbance.
"""
from __future__ import annotations

import sys

import numpy as np

from vps_centroid.extract import ESTIMATORS
from vps_centroid.sim.effects import WAVEFORMS

from ..cli import CliError, write_json

NAME = "videolink"
HELP = "video-link noise, amplitude and cable length vs repeatability (section 3.2.3, simulated)"

FT_M = 0.3048
#: the test camera's optical blur (px): section 3.2.3.1's "black and white CCD camera" has a
#: lens and a CCD whose point spread is about a pixel; 0.8 px is a well-focused one
BLUR_PX = 0.8
#: sync separator input low-pass (MHz): the slicer sees the 140 ns edge as 377 ns
SYNC_FILTER_MHZ = 1.0
#: line-lock PLL time constant (lines)
PLL_LINES = 5.0
#: the sweep generator's law over its two decades
SWEEP_LAW = "log"
PAPER = {
    "noise": "150 mV: about 0.05 px x, 0.03 px y; 15 mV: about 0.02 px x, 0.01 px y (both waveforms)",
    "amplitude": "1.5 -> 0.6 Vpp: change < 0.004 px in x and y",
    "cable": "0 -> 700 ft: change < 0.007 px in x and y",
}


def add_arguments(p) -> None:
    p.add_argument("--base", default="board_sync",
                   help="preset the link is added to (default board_sync: its jitter is the floor, "
                        "0.0206 / 0.0110 px with the default blur, near the paper's 15 mV 0.02 / 0.01 px)")
    p.add_argument("--frames", type=int, default=150, help="images per point")
    p.add_argument("--radius", type=float, default=15.0)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--repeats", type=int, default=1,
                   help="recordings per point, seeds SEED..SEED+N-1: mean and seed-to-seed std")
    p.add_argument("--blur-px", type=float, default=BLUR_PX,
                   help=f"optical blur of the test camera (Gaussian PSF sigma, px; default {BLUR_PX})")
    p.add_argument("--plate-level", type=float, default=30.0, help="black plate gray level (8-bit)")
    p.add_argument("--circle-level", type=float, default=220.0, help="white dot gray level (8-bit)")
    p.add_argument("--sync-filter-mhz", type=float, default=SYNC_FILTER_MHZ,
                   help="bandwidth of the digitizer's sync-separator input filter (MHz; 0: none, "
                        f"the camera's 140 ns edge; default {SYNC_FILTER_MHZ})")
    p.add_argument("--sweep", choices=("linear", "log"), default=SWEEP_LAW,
                   help=f"frequency law of the sawtooth's 100 kHz - 10 MHz sweep (default {SWEEP_LAW})")
    p.add_argument("--pll-lines", type=float, default=PLL_LINES,
                   help="time constant of the digitizer's line-lock PLL (lines; 0: every line restarts "
                        f"on its own sync edge; default {PLL_LINES:g})")
    p.add_argument("--estimator", choices=ESTIMATORS, default="binary")
    p.add_argument("--noise-mv", default="15,30,60,100,150")
    p.add_argument("--waveform", choices=WAVEFORMS, action="append",
                   help="noise waveform(s) to sweep (repeatable; default both)")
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


def measure(extra, *, base: str, frames: int, radius: float, seed: int, estimator: str,
            blur_px: float = 0.0, plate_level: float | None = None,
            circle_level: float | None = None) -> tuple[float, float, int]:
    """(std x px, std y px, features found) of a stationary run with ``extra`` effects, std
    averaged over the features: white-on-black dots of ``radius`` px blurred by a Gaussian PSF
    of ``blur_px``."""
    from vps_centroid.errors import RecordingError
    from vps_centroid.sim.presets import preset_effects
    from vps_centroid.sim.scene import Scene
    from vps_centroid.sim.simulator import Simulator

    from ..series import series_from_simulation
    from ..stats import repeatability

    scene = Scene.stationary(radius_px=radius, blur_sigma_px=blur_px, plate_level=plate_level,
                             circle_level=circle_level)
    sim = Simulator(scene, preset_effects(base) + tuple(extra), seed=seed)
    try:
        fs = series_from_simulation(sim, frames, estimator=estimator)
    except RecordingError as exc:
        raise CliError(f"{', '.join(e.name for e in extra) or base}: {exc}; large line shifts (no "
                       "--pll-lines, a low --sync-filter-mhz) make ragged blobs the shape test rejects") from None
    rep = repeatability(fs.x, fs.y)
    return float(rep.std_x), float(rep.std_y), int(fs.x.shape[1])


def link_noise(mv: float, waveform: str, args):
    """The section 3.2.3.1 interference with the digitizer of ``args`` (sync filter, PLL)."""
    from vps_centroid.sim.effects import CoherentNoise
    f = float(args.sync_filter_mhz)
    return CoherentNoise(amplitude_mv=mv, waveform=waveform, sync_filter_hz=f * 1e6 if f > 0 else None,
                         sync_pll_lines=float(args.pll_lines), sweep_law=args.sweep)


def sweeps(args) -> dict:
    from vps_centroid.sim.effects import Gain, Lowpass

    kw = dict(base=args.base, frames=args.frames, radius=args.radius, estimator=args.estimator,
              blur_px=args.blur_px, plate_level=args.plate_level, circle_level=args.circle_level)
    seeds = [args.seed + k for k in range(args.repeats)]
    which = args.only or ["noise", "amplitude", "cable"]
    plan = []
    if "noise" in which:
        for wf in args.waveform or WAVEFORMS:
            for mv in _floats(args.noise_mv, "noise-mv"):
                plan.append(("noise", f"{wf} {mv:g} mV", mv, [link_noise(mv, wf, args)], wf))
    if "amplitude" in which:
        for v in _floats(args.amplitude_vpp, "amplitude-vpp"):
            plan.append(("amplitude", f"{v:g} Vpp", v, [Gain(amplitude_vpp=v)], ""))
    if "cable" in which:
        for ft in _floats(args.cable_ft, "cable-ft"):
            fx = [Lowpass(cable_length_m=ft * FT_M)] if ft > 0 else []
            plan.append(("cable", f"{ft:g} ft", ft, fx, ""))
    out = {k: [] for k in which}
    for n, (sweep, label, value, fx, wf) in enumerate(plan):
        m = np.array([measure(fx, seed=s, **kw) for s in seeds])
        r = m[:, :2]
        sx, sy = r.mean(axis=0)
        row = {"label": label, "value": value, "waveform": wf, "std_x": float(sx), "std_y": float(sy),
               "features": int(m[:, 2].min())}
        if len(seeds) > 1:
            row["spread_x"], row["spread_y"] = (float(v) for v in r.std(axis=0, ddof=1))
            row["seeds"] = seeds
        out[sweep].append(row)
        print(f"  [{n + 1}/{len(plan)}] {sweep}: {label}: std x {sx:.4f} px, std y {sy:.4f} px", file=sys.stderr)
    return out


def verdicts(res: dict, n_frames: int = 150, link=None) -> list[str]:
    """Our findings beside the paper's, with where the model departs (beyond 25 % of the paper's
    noise numbers; the amplitude and cable limits as the paper states them). ``link``: the
    CoherentNoise the noise rows used (for the sync shift quoted), default the command's."""
    lines = []
    if "noise" in res:
        for wf in WAVEFORMS:
            rows = [r for r in res["noise"] if r["waveform"] == wf]
            if len(rows) < 2:
                continue
            lo, hi = min(rows, key=lambda r: r["value"]), max(rows, key=lambda r: r["value"])
            lines.append(f"noise ({wf}): {lo['label']}: x {lo['std_x']:.4f}, y {lo['std_y']:.4f} px; "
                         f"{hi['label']}: x {hi['std_x']:.4f}, y {hi['std_y']:.4f} px  [paper: {PAPER['noise']}]")
            dep = []
            for ax, ref in (("x", 0.05), ("y", 0.03)):
                v = hi[f"std_{ax}"]
                if hi["value"] >= 100 and not (ref / 1.25 <= v <= ref * 1.25):
                    why = {"x": "x rises through the sync (line shifts, up to "
                                f"{_sync_shift_px(hi['value'], link):.2f} px on a hit line's edge, smoothed by the "
                                "PLL) and the noise on the dots' left and right edges",
                           "y": "y rises only through the noise on the dots' top and bottom edges (scaled by "
                                "the blur: --blur-px) and the binary y of horizontally shifted lines"}[ax]
                    dep.append(f"{ax} at {hi['label']} is {v / ref:.2f}x the paper's {ref} px: {why}")
            for ax, ref in (("x", 0.02), ("y", 0.01)):
                v = lo[f"std_{ax}"]
                if lo["value"] <= 20 and not (ref / 1.25 <= v <= ref * 1.25):
                    dep.append(f"{ax} at {lo['label']} is {v / ref:.2f}x the paper's {ref} px: the floor is the "
                               "base preset's jitter, and a small disturbance moves a binary centroid by "
                               "whole-pixel flips, whose std grows as about the square root of its amplitude, "
                               "so the model levels out later than the paper")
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


def _sync_shift_px(mv: float, link=None, width: int = 640) -> float:
    """Line-start error (px) of ``mv`` mV on the sync edge, before the PLL, for the digitizer of
    ``link`` (a CoherentNoise; default this command's: 1 MHz sync filter)."""
    from dataclasses import replace

    from vps_centroid.sim.effects import CoherentNoise, VideoTiming
    base = link or CoherentNoise(sync_filter_hz=SYNC_FILTER_MHZ * 1e6, sync_pll_lines=PLL_LINES)
    return replace(base, amplitude_mv=mv).max_sync_shift_px(VideoTiming(), width)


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
            for axis, style in (("x", "o-"), ("y", "s--")):
                err = [r.get(f"spread_{axis}", 0.0) for r in rows]     # seed-to-seed std (--repeats)
                ax.errorbar(v, [r[f"std_{axis}"] for r in rows], yerr=err if any(err) else None, fmt=style,
                            capsize=2, label=f"{axis} {wf}".strip())
        if k in ("amplitude", "cable"):
            limit = {"amplitude": 0.004, "cable": 0.007}[k]
            for axis in ("x", "y"):
                vals = [r[f"std_{axis}"] for r in res[k]]
                mid = 0.5 * (max(vals) + min(vals))
                ax.axhspan(mid - limit / 2, mid + limit / 2, color="0.88", zorder=0,
                           label=f"paper: change < {limit} px (band {limit} px wide)" if axis == "x" else None)
        if k == "noise":
            ax.plot([15, 150], [0.02, 0.05], "k^", mfc="none", ms=9, mew=1.5, zorder=5, label="paper x (about)")
            ax.plot([15, 150], [0.01, 0.03], "kv", mfc="none", ms=9, mew=1.5, zorder=5, label="paper y (about)")
        ax.set_xlabel(xl[k])
        ax.set_ylabel("centroid std (px)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Section 3.2.3 in simulation: video link vs repeatability (error bars: seed-to-seed std)",
                 fontsize=10)
    save_figure(fig, path)


def run(args) -> int:
    if args.frames < 3:
        raise CliError(f"--frames must be >= 3, got {args.frames}")
    if args.repeats < 1:
        raise CliError(f"--repeats must be >= 1, got {args.repeats}")
    if not (args.sync_filter_mhz >= 0 and args.pll_lines >= 0):
        raise CliError(f"--sync-filter-mhz and --pll-lines must be >= 0, got {args.sync_filter_mhz}, "
                       f"{args.pll_lines}")
    res = sweeps(args)
    lines = [f"base preset {args.base}, {args.frames} frames x {args.repeats} seed(s) per point, white dots "
             f"(gray {args.circle_level:g} on {args.plate_level:g}) of radius {args.radius:g} px, blur "
             f"{args.blur_px:g} px, {args.estimator} centroid; digitizer: sync filter "
             f"{args.sync_filter_mhz:g} MHz, line-lock PLL {args.pll_lines:g} lines; {args.sweep} sweep"]
    for k, rows in res.items():
        for r in rows:
            sp = (f"  (seed spread {r['spread_x']:.4f} / {r['spread_y']:.4f})" if "spread_x" in r else "")
            if r["features"] < 36:
                sp += f"  [only {r['features']} circles found]"
            lines.append(f"  {k:<9} {r['label']:<22} std x {r['std_x']:.4f} px   std y {r['std_y']:.4f} px{sp}")
    link = link_noise(1.0, "square", args)
    found = verdicts(res, args.frames, link)
    lines += found
    if args.plot:
        plot(res, args.plot)
        lines.append(f"-> {args.plot}")
    write_json(args.json, {"results": res, "paper": PAPER, "findings": found,
                           "frames": args.frames, "repeats": args.repeats, "base": args.base,
                           "scene": {"radius_px": args.radius, "blur_px": args.blur_px,
                                     "plate_level": args.plate_level, "circle_level": args.circle_level},
                           "digitizer": {"sync_filter_mhz": args.sync_filter_mhz, "pll_lines": args.pll_lines},
                           "sweep": args.sweep})
    if args.json != "-":
        print("\n".join(lines))
    return 0
