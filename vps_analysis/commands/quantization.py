"""``vps_analysis quantization``: the section 3.1 sweep (Fig. 2) with our estimators."""
from __future__ import annotations

import sys

import numpy as np

from vps_centroid.errors import ParameterError
from vps_centroid.extract import ESTIMATORS

from ..cli import write_json
from ..quantization import CONVENTIONS, PAPER_STD_R20, loglog_slope, quantization_study

NAME = "quantization"
HELP = "spatial quantization error vs circle radius (paper section 3.1, Fig. 2)"
DESCRIPTION = HELP + "\n\nConventions: " + CONVENTIONS + "."


def parse_range(text: str) -> np.ndarray:
    """``2:50`` (step 1), ``2:50:0.5`` or ``10,15,20`` -> radii."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) not in (2, 3):
                raise ValueError
            lo, hi = parts[0], parts[1]
            st = parts[2] if len(parts) == 3 else 1.0
            if st <= 0 or hi < lo:
                raise ValueError
            return np.arange(lo, hi + st / 2, st)
        return np.array([float(p) for p in text.split(",") if p.strip()])
    except ValueError:
        raise ParameterError(f"--radii must look like 2:50, 2:50:0.5 or 10,15,20; got {text!r}") from None


def add_arguments(p) -> None:
    p.add_argument("--radii", default="2:50", help="radii in px: LO:HI[:STEP] or a list (default 2:50)")
    p.add_argument("--step", type=float, default=0.05, help="sub-pixel offset step in px (default 0.05)")
    p.add_argument("--estimators", default=",".join(ESTIMATORS),
                   help="comma-separated estimators (default binary,weighted,ellipse)")
    p.add_argument("--render", choices=("pathre16", "exact"), default="pathre16",
                   help="pathre16: the paper's 16x16 perimeter sub-pixels (default); exact: analytic area")
    p.add_argument("--json", metavar="F", help="write results as JSON to F ('-' for stdout)")
    p.add_argument("--plot", metavar="F.png", help="write Fig. 2 with our curves to F.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def plot(result, path) -> None:
    from ..plotting import new_figure, save_figure
    fig, ax = new_figure()
    styles = {"binary": "-", "weighted": "--", "ellipse": ":"}
    for e in result.std_x:
        ax.loglog(result.radius_px, result.std_x[e], styles.get(e, "-"), label=f"{e} ({result.render[e]})")
    ax.plot([20.0], [PAPER_STD_R20], "ro", label=f"paper, R = 20 px: {PAPER_STD_R20} px")
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    ax.set_xticks([2, 3, 5, 10, 20, 30, 50])
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("circle radius R (px)")
    ax.set_ylabel("std of centroid error in x or y (px)")
    ax.set_title("Spatial quantization error (seed paper Fig. 2), 21 x 21 sub-pixel offsets")
    ax.legend(fontsize=8)
    save_figure(fig, path)


def summary_lines(result) -> list[str]:
    lines = [f"conventions: {CONVENTIONS}"]
    header = f"{'estimator':<9} {'std x @R=20':>12} {'std y @R=20':>12} {'log-log slope':>14}"
    lines.append(header)
    for e in result.std_x:
        sx, sy = result.at(e, 20.0)
        slope = loglog_slope(result.radius_px, result.std_x[e]) if len(result.radius_px) > 1 else float("nan")
        lines.append(f"{e:<9} {sx:>12.6f} {sy:>12.6f} {slope:>14.3f}")
    if 20.0 in set(np.round(result.radius_px, 6)) and "binary" in result.std_x:
        sx, _ = result.at("binary", 20.0)
        lines.append(f"paper (binary, R = 20 px): {PAPER_STD_R20} px; ours {sx:.6f} px "
                     f"({100 * (sx / PAPER_STD_R20 - 1):+.1f} %)")
    return lines


def run(args) -> int:
    radii = parse_range(args.radii)
    estimators = [e.strip() for e in args.estimators.split(",") if e.strip()]
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(total=len(radii), desc="radii", unit="R", file=sys.stderr, leave=False)
    result = quantization_study(radii, step=args.step, estimators=estimators, render=args.render,
                                progress=(lambda r: bar.update(1)) if bar is not None else None)
    if bar is not None:
        bar.close()
    write_json(args.json, result.to_json())
    if args.plot:
        plot(result, args.plot)
    if args.json != "-":
        print("\n".join(summary_lines(result)))
    return 0
