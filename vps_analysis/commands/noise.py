"""``vps_analysis noise RECORDING``: gray-level noise by section 3.2.1 — the std of each
pixel over ``--frames`` images (100 in the paper) in regions of nearly constant gray level;
average, maximum and minimum per region (Fig. 3)."""
from __future__ import annotations

import numpy as np

from ..cli import CliError, write_json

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
    ax.set_xlabel("region gray level (8-bit)")
    ax.set_ylabel("per-pixel std over images (gray levels)")
    ax.set_title(f"Fig. 3 style: gray-level noise, {regions[0].n_images} images", fontsize=10)
    ax.legend(fontsize=8)
    save_figure(fig, path)


def run(args) -> int:
    import warnings

    from ..bag import TruncatedRecordingWarning, open_bag
    from ..stats.graynoise import PixelMoments, find_flat_regions, region_noise

    if args.frames < 2:
        raise CliError(f"--frames must be >= 2, got {args.frames}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedRecordingWarning)
        bag = open_bag(args.recording)
    mom = PixelMoments()
    dtype = None
    for fr in bag.images(args.image_topic):
        mom.add(fr.image)
        dtype = fr.image.dtype
        if mom.n >= args.frames:
            break
    if mom.n < 2:
        raise CliError(f"{args.recording}: {mom.n} image(s); a per-pixel std needs at least 2")
    scale = 1.0 if dtype == np.uint8 else 1.0 / 257.0
    boxes = [_parse_box(b) for b in args.region] if args.region else \
        find_flat_regions(mom.mean, size=args.size, max_regions=args.max_regions, scale=scale)
    if not boxes:
        raise CliError(f"no region of {args.size} x {args.size} px with a nearly constant gray level; "
                       "give --region X,Y,W,H")
    regs = region_noise(mom, boxes, scale=scale)
    lines = [f"{mom.n} images{' (fewer than asked: the recording ended)' if mom.n < args.frames else ''}; "
             f"per-pixel std in {len(regs)} region(s) (gray levels, 8-bit scale):"]
    for r in regs:
        lines.append(f"  level {r.level:6.1f} at {r.box}: average {r.mean_std:.3f}, max {r.max_std:.3f}, "
                     f"min {r.min_std:.3f}; without rounding noise {r.mean_std_corrected:.3f}")
    if len(regs) >= 2:
        sl = np.polyfit([r.level for r in regs], [r.mean_std for r in regs], 1)[0]
        lines.append(f"  trend {sl * 100:+.3f} gray levels per 100 levels of intensity "
                     f"(paper: about 1 or less, decreasing with intensity, levels {PAPER_LEVELS})")
    if args.plot:
        plot(regs, args.plot)
        lines.append(f"-> {args.plot}")
    write_json(args.json, {"n_images": mom.n, "regions": [r.to_dict() for r in regs],
                           "paper_levels": PAPER_LEVELS})
    if args.json != "-":
        print("\n".join(lines))
    return 0
