"""``vps_analysis area``: section 3.2.4 — centroid repeatability against target radius
(Fig. 11), with the slope of log std vs log radius.

Either give recordings of targets of different radius (``RECORDING...``; the radius of
each is measured from its mean blob area), or ``--simulate`` to render the paper's
experiment: radii 28-84 px through a preset (camera-driven sync by default), ``--frames``
images each, ``--repeats`` runs averaged as the paper did.
"""
from __future__ import annotations

import sys

import numpy as np

from ..cli import CliError, add_estimator_argument, require_path, write_json

NAME = "area"
HELP = "repeatability vs target radius (section 3.2.4, Fig. 11) with the log-log slope"

PAPER_RADII = (28.0, 42.0, 56.0, 70.0, 84.0)


def add_arguments(p) -> None:
    p.add_argument("recordings", nargs="*", metavar="RECORDING")
    p.add_argument("--simulate", action="store_true", help="render the experiment instead")
    p.add_argument("--radii", default=",".join(str(int(r)) for r in PAPER_RADII), help="px, comma-separated")
    p.add_argument("--preset", default="camera_sync")
    p.add_argument("--frames", type=int, default=300, help="images per radius and repeat (paper: 1000)")
    p.add_argument("--repeats", type=int, default=1, help="runs per radius (paper: 5)")
    p.add_argument("--seed", type=int, default=0)
    add_estimator_argument(p, default="binary")
    p.add_argument("--plot", metavar="PNG")
    p.add_argument("--json", metavar="F")


def simulate_radius(radius_px: float, *, preset: str, frames: int, seed: int, estimator: str):
    """(std_x, std_y, std_area, measured radius) of a 2 x 2 target of ``radius_px`` circles."""
    from vps_centroid.sim.presets import preset_effects
    from vps_centroid.sim.scene import Scene
    from vps_centroid.sim.simulator import Simulator
    from vps_centroid.target import Target

    from ..series import series_from_simulation
    from ..stats import repeatability

    r_m = 0.0125
    tgt = Target(2, 2, 3.0 * r_m, r_m, "bright")
    scene = Scene.stationary(radius_px=radius_px, target=tgt, width=640, height=480,
                             offset_px=tuple(np.random.default_rng(seed).uniform(-0.5, 0.5, 2)))
    sim = Simulator(scene, preset_effects(preset), seed=seed)

    fs = series_from_simulation(sim, frames, estimator=estimator)
    rep = repeatability(fs.x, fs.y, fs.area)
    rad = float(np.sqrt(np.nanmean(fs.area) / np.pi))
    return rep.std_x, rep.std_y, rep.std_area, rad


def plot(trend, path, std_area=None) -> None:
    from ..plotting import new_figure, save_figure
    fig, ax = new_figure(6.5, 4.2)
    r = trend.radius_px
    ax.loglog(r, trend.std_x_px, "o-", label=f"x (horizontal): slope {trend.slope_x:+.2f}")
    ax.loglog(r, trend.std_y_px, "s-", label=f"y (vertical): slope {trend.slope_y:+.2f}")
    ax.loglog(r, trend.std_x_px[0] * (r / r[0]) ** -0.5, ":", color="gray", label="independent lines: r^-1/2")
    from matplotlib.ticker import FormatStrFormatter as matplotlib_fmt
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    ax.set_xticks(r)
    vals = np.concatenate([trend.std_x_px, trend.std_y_px])
    ax.set_yticks(np.geomspace(vals.min(), vals.max(), 5))
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_major_formatter(matplotlib_fmt("%.4f"))
    ax.set_xlabel("target radius in the image (px)")
    ax.set_ylabel("std of the centroid (px)")
    ax.set_title("Fig. 11 style: effect of target area on repeatability", fontsize=10)
    ax.legend(fontsize=8)
    save_figure(fig, path)


def run(args) -> int:
    from ..series import series_from_recording
    from ..stats import repeatability
    from ..stats.area import area_trend

    rows = []
    if args.simulate:
        try:
            radii = [float(v) for v in args.radii.split(",")]
        except ValueError:
            raise CliError(f"--radii must be comma-separated numbers, got {args.radii!r}") from None
        if args.frames < 3 or args.repeats < 1:
            raise CliError(f"--frames must be >= 3 and --repeats >= 1, got {args.frames}, {args.repeats}")
        for r in radii:
            reps = [simulate_radius(r, preset=args.preset, frames=args.frames, seed=args.seed + 1000 * k + int(r),
                                    estimator=args.estimator) for k in range(args.repeats)]
            m = np.mean(np.array(reps), axis=0)
            print(f"  r = {r:g} px: std x {m[0]:.4f}, y {m[1]:.4f} px ({args.repeats} run(s) of {args.frames} "
                  "frames)", file=sys.stderr)
            rows.append({"source": f"simulated {args.preset}, r = {r:g} px", "radius_px": float(m[3]),
                         "std_x": float(m[0]), "std_y": float(m[1]), "std_area": float(m[2])})
    else:
        for path in args.recordings:
            require_path(path)
        if len(args.recordings) < 2:
            raise CliError("give at least 2 recordings of different radius, or --simulate")
        for path in args.recordings:
            fs = series_from_recording(path, estimator=args.estimator, progress=sys.stderr.isatty())
            rep = repeatability(fs.x, fs.y, fs.area)
            rows.append({"source": str(path), "radius_px": float(np.sqrt(np.nanmean(fs.area) / np.pi)),
                         "std_x": rep.std_x, "std_y": rep.std_y, "std_area": rep.std_area})
    tr = area_trend([r["radius_px"] for r in rows], [r["std_x"] for r in rows], [r["std_y"] for r in rows])
    lines = ["radius (px)   std x (px)   std y (px)   std area (px^2)   source"]
    for r in sorted(rows, key=lambda r: r["radius_px"]):
        lines.append(f"{r['radius_px']:10.1f}   {r['std_x']:10.4f}   {r['std_y']:10.4f}   {r['std_area']:15.3f}   "
                     f"{r['source']}")
    se = lambda v: "" if not np.isfinite(v) else f" ± {v:.2f}"  # noqa: E731
    lines.append(f"slope of log std vs log radius: x {tr.slope_x:+.2f}{se(tr.slope_x_se)}, "
                 f"y {tr.slope_y:+.2f}{se(tr.slope_y_se)} (independent line jitter alone: x -0.5; the paper: "
                 "x falls significantly, y only slightly)")
    if args.plot:
        plot(tr, args.plot)
        lines.append(f"-> {args.plot}")
    write_json(args.json, {"rows": rows, "trend": tr.to_dict()})
    if args.json != "-":
        print("\n".join(lines))
    return 0
