"""``vps_analysis report RECORDING --out DIR``: everything section 3.2.2 computes, and the
section 3.2.1 gray-level noise of the recording's images (the ``noise`` command's
analysis, Fig. 3), as one self-contained HTML page (and Markdown) with PNG figures like the
paper's, a comparison with the paper's configurations and ``DIR/summary.json`` (its
``noise`` key is null when the recording has no images or no flat region)."""
from __future__ import annotations

from pathlib import Path

from ..cli import write_json
from ._recording import salvage_of
from .repeatability import add_recording_arguments, analyse_series, check_enough, load_series

NAME = "report"
HELP = "HTML + Markdown report of a recording with the paper's figures and summary.json"


def add_arguments(p) -> None:
    add_recording_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--block-size", type=int, default=32, metavar="M")
    p.add_argument("--max-lag", type=int, default=500, metavar="L")
    p.add_argument("--alpha", type=float, default=0.001)
    p.add_argument("--title", help="page title (default: the recording's name)")
    p.add_argument("--json", metavar="F", help="also write summary.json's content to F")
    p.add_argument("--noise-frames", type=int, default=100, metavar="N",
                   help="images for the section 3.2.1 gray-noise section (paper: 100)")
    p.add_argument("--noise-size", type=int, default=30, metavar="PX",
                   help="side of the flat regions of the gray-noise section (paper: 30)")


def gray_noise_section(args, out: Path):
    """(result or None, JSON dict or None, figure path or None, note) of section 3.2.1 on
    the recording's images; a recording without images or flat regions gives a note."""
    from vps_centroid.errors import VpsError

    from ..cli import CliError
    from . import noise

    try:
        res = noise.analyse_recording(args.recording, image_topic=args.image_topic, frames=args.noise_frames,
                                      salvage=salvage_of(args),
                                      size=args.noise_size)
    except (CliError, VpsError) as exc:
        return None, None, None, f"gray-level noise (section 3.2.1) not computed: {exc}"
    fig = out / "fig3_gray_noise.png"
    noise.plot(res["regions"], fig)
    return res, noise.result_dict(res), fig, ""


#: fewer frames than this give no figure worth drawing (a spectrum, an ACF, block means need a few)
MIN_REPORT_FRAMES = 10


def build_report(args, *, pages: bool = True):
    """Write the report of ``args.recording`` into ``args.out``; (RecordingAnalysis, FeatureSeries,
    GrayNoiseSection, page path, summary.json dict). ``pages=False``: summary.json only (no
    figures, page None). Used by ``run`` and ``batch``."""
    import sys
    import time

    from ..cli import require_path
    from ..report.figures import all_figures
    from ..report.paper import CONFIGS
    from ..report.text import GrayNoiseSection, write_html, write_markdown
    from ..stats import summary_dict

    require_path(args.recording)
    tty = sys.stderr.isatty()
    t0 = time.perf_counter()

    def stage(what):                     # progress between the stages, on a terminal
        if tty:
            print(f"report: {what} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

    fs = load_series(args)
    stage(f"analysing {fs.n_frames} frames x {len(fs.ids)} features")
    ra, x, y, a = analyse_series(fs, args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = summary_dict(ra)
    data["source"] = fs.source
    data["truncated"] = fs.truncated
    check_enough(ra, fs, str(out / "summary.json"), data)
    if ra.timebase.n_frames < MIN_REPORT_FRAMES:
        from ..cli import CliError

        raise CliError(f"{args.recording}: {ra.timebase.n_frames} frame(s); the report's figures need at least "
                       f"{MIN_REPORT_FRAMES}: use `repeatability` for shorter recordings (summary.json is written)")
    stage("gray-level noise of the images")
    nres, data["noise"], nfig, nnote = gray_noise_section(args, out)
    if nnote:
        data["noise_note"] = nnote
    write_json(str(out / "summary.json"), data)
    write_json(args.json, data)
    gn = GrayNoiseSection(nres, nfig, nnote)
    if not pages:
        return ra, fs, gn, None, data
    stage("figures")
    figs = all_figures(ra, x, y, a, out, paper=CONFIGS[:3])
    title = args.title or f"Repeatability of {Path(args.recording).name}"
    write_markdown(ra, figs, out / "report.md", title=title, source=fs.source, noise=gn)
    page = write_html(ra, figs, out / "report.html", title=title, source=fs.source, noise=gn)
    return ra, fs, gn, page, data


def run(args) -> int:
    from ..report.text import summary_lines

    ra, fs, gn, page, _ = build_report(args)
    out = Path(args.out)
    print("\n".join(summary_lines(ra, fs.source)))
    print("\n".join(gn.lines()))
    print(f"report: {page}  (Markdown: {out / 'report.md'}, data: {out / 'summary.json'})")
    return 0
