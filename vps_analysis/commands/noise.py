"""``vps_analysis noise RECORDING``: gray-level noise by section 3.2.1 — the std of each
pixel over ``--frames`` images (100 in the paper) in regions of nearly constant gray level;
average, maximum and minimum per region (Fig. 3)."""
from __future__ import annotations

import numpy as np

from ..cli import CliError, write_json
from ._recording import add_salvage_option, salvage_of

NAME = "noise"
HELP = "gray-level noise (section 3.2.1, Fig. 3): per-pixel std over N images in flat regions"

PAPER_LEVELS = (55, 135, 200, 245)


def add_arguments(p) -> None:
    p.add_argument("recording", metavar="RECORDING", help=".mcap file or rosbag2 directory with images")
    p.add_argument("--image-topic")
    p.add_argument("--frames", type=int, default=100, help="images used (paper: 100)")
    p.add_argument("--size", type=int, default=30, help="region side (px; paper: 30)")
    p.add_argument("--region", action="append", metavar="X,Y,W,H",
                   help="a region (px); repeat for several; default: found automatically")
    p.add_argument("--max-regions", type=int, default=4)
    p.add_argument("--plot", metavar="PNG", help="write a Fig. 3 style plot")
    p.add_argument("--json", metavar="F")
    add_salvage_option(p)


def _parse_box(text):
    try:
        v = [int(t) for t in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 4:
        raise CliError(f"--region must be X,Y,W,H in px, got {text!r}")
    return tuple(v)


def plot(regions, path) -> None:
    from ..plotting import new_figure, save_figure
    fig, ax = new_figure(6, 4)
    lv = [r.level for r in regions]
    ax.plot(lv, [r.mean_std for r in regions], "o-", label="average")
    ax.plot(lv, [r.max_std for r in regions], "v--", label="maximum")
    ax.plot(lv, [r.min_std for r in regions], "^--", label="minimum")
    ax.plot(lv, [r.mean_std_corrected for r in regions], "s:", label="average, rounding removed (Sheppard)")
    top = 1.5 * max(max(r.max_std for r in regions), 1e-3)   # room for the legend
    if len(regions) >= 3:
        ax.set_xlim(0, 255)                               # the whole 8-bit range, as Fig. 3
    else:
        # one or two levels make no curve: show them close up, with their numbers and why
        ax.set_xlim(min(lv) - 40, max(lv) + 40)
        for r in regions:
            ax.vlines(r.level, r.min_std, r.max_std, color="0.5", lw=1)
            ax.annotate(f"level {r.level:.0f}: average {r.mean_std:.3f}, min {r.min_std:.3f}, max {r.max_std:.3f}",
                        (r.level, r.mean_std), xytext=(6, 0), textcoords="offset points", fontsize=7, va="center")
        ax.text(0.02, 0.97, f"only {len(regions)} flat region(s) in view: Fig. 3's fall with intensity needs "
                "regions\nat several gray levels (the paper: 55, 135, 200, 245)", transform=ax.transAxes,
                fontsize=7, va="top", color="0.3")
        top *= 1.4
    ax.set_ylim(0, top)
    ax.set_xlabel("region gray level (8-bit)")
    ax.set_ylabel("per-pixel std over images (gray levels)")
    ax.set_title(f"Fig. 3 style: gray-level noise, {regions[0].n_images} images", fontsize=10)
    ax.legend(fontsize=8, loc="upper right", ncol=2)
    save_figure(fig, path)


def analyse_recording(recording, *, image_topic=None, frames: int = 100, size: int = 30, regions=None,
                      max_regions: int = 4, salvage: bool = False) -> dict:
    """Section 3.2.1 on the first ``frames`` images of a recording.

    Returns ``{"n_images", "frames_asked", "regions": [RegionNoise], "trend_per_100_levels"}``
    (trend: slope of the average std against gray level x 100, None with one region).
    Raises CliError when there are fewer than 2 images or no flat region.
    """
    import warnings

    from ..bag import TruncatedRecordingWarning, open_bag
    from ..stats.graynoise import PixelMoments, find_flat_regions, region_noise

    if frames < 2:
        raise CliError(f"--frames must be >= 2, got {frames}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedRecordingWarning)
        bag = open_bag(recording, salvage=salvage)
    mom = PixelMoments()
    dtype = None
    for fr in bag.images(image_topic):
        mom.add(fr.image)
        dtype = fr.image.dtype
        if mom.n >= frames:
            break
    if mom.n < 2:
        raise CliError(f"{recording}: {mom.n} image(s); a per-pixel std needs at least 2")
    scale = 1.0 if dtype == np.uint8 else 1.0 / 257.0
    boxes = list(regions) if regions else \
        find_flat_regions(mom.mean, size=size, max_regions=max_regions, scale=scale)
    if not boxes:
        raise CliError(f"no region of {size} x {size} px with a nearly constant gray level; "
                       "give --region X,Y,W,H")
    regs = region_noise(mom, boxes, scale=scale)
    trend = None
    if len(regs) >= 2:
        trend = float(np.polyfit([r.level for r in regs], [r.mean_std for r in regs], 1)[0]) * 100.0
    return {"n_images": mom.n, "frames_asked": int(frames), "regions": regs, "trend_per_100_levels": trend}


def result_lines(res: dict) -> list[str]:
    """Human-readable lines of :func:`analyse_recording`'s result."""
    regs = res["regions"]
    short = " (fewer than asked: the recording ended)" if res["n_images"] < res["frames_asked"] else ""
    lines = [f"{res['n_images']} images{short}; per-pixel std in {len(regs)} region(s) (gray levels, 8-bit scale):"]
    for r in regs:
        lines.append(f"  level {r.level:6.1f} at {r.box}: average {r.mean_std:.3f}, max {r.max_std:.3f}, "
                     f"min {r.min_std:.3f}; without rounding noise {r.mean_std_corrected:.3f}")
    if res["trend_per_100_levels"] is not None:
        lines.append(f"  trend {res['trend_per_100_levels']:+.3f} gray levels per 100 levels of intensity "
                     f"(paper: about 1 or less, decreasing with intensity, levels {PAPER_LEVELS})")
    return lines


def result_dict(res: dict) -> dict:
    """JSON form of :func:`analyse_recording`'s result (the ``noise`` command's and the
    report's ``summary.json["noise"]``)."""
    return {"n_images": res["n_images"], "regions": [r.to_dict() for r in res["regions"]],
            "trend_per_100_levels": res["trend_per_100_levels"], "paper_levels": PAPER_LEVELS}


def run(args) -> int:
    boxes = [_parse_box(b) for b in args.region] if args.region else None
    res = analyse_recording(args.recording, image_topic=args.image_topic, frames=args.frames, size=args.size,
                            regions=boxes, max_regions=args.max_regions, salvage=salvage_of(args))
    lines = result_lines(res)
    if args.plot:
        plot(res["regions"], args.plot)
        lines.append(f"-> {args.plot}")
    write_json(args.json, result_dict(res))
    if args.json != "-":
        print("\n".join(lines))
    return 0
