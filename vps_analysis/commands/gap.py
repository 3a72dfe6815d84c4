"""``vps_analysis gap RECORDING --target T.yaml``: sim-to-real gap diagnosis.

Also ``vps_analysis gap --summary bags/paper_measurements.yaml``: the same questions asked
of published summary statistics (fit some numbers, predict the others).
"""
from __future__ import annotations

import sys
import time

from vps_centroid.errors import RecordingError
from vps_centroid.extract import ESTIMATORS
from vps_centroid.target import load_target

from ..cli import CliError, write_json

NAME = "gap"
HELP = "diagnose the sim-to-real gap of a recording: where, which catalogue effect, how far (held out)"


def add_arguments(p) -> None:
    p.add_argument("recording", nargs="?", metavar="RECORDING", help=".mcap file or rosbag2 directory")
    p.add_argument("--target", metavar="T.yaml", help="target file (default: the packaged 6x6)")
    p.add_argument("--estimator", choices=ESTIMATORS, default="weighted",
                   help="weighted (default; binary's phase-dependent response makes it a poor instrument)")
    p.add_argument("--polarity", choices=("bright", "dark"), help="default: the target file's")
    p.add_argument("--image-topic", metavar="TOPIC", help="image topic (default: found by type)")
    p.add_argument("--replicas", type=int, default=6, help="independent baseline simulations (default 6)")
    p.add_argument("--blocks", type=int, help="time blocks, even fit / odd held out (default 4 from 60 s, else 2)")
    p.add_argument("--max-frames", type=int, help="use only the first N frames")
    p.add_argument("--seed", type=int, default=12345, help="master seed of the simulations")
    p.add_argument("--summary", metavar="PAPER.yaml",
                   help="summary-statistics mode: published numbers instead of a recording")
    p.add_argument("--json", metavar="F", help="write the result as JSON ('-' for stdout)")
    p.add_argument("--report", metavar="DIR", help="write gap.md / gap.html with figures into DIR")


def _frames(bag, topic, limit):
    first = None
    for k, fr in enumerate(bag.images(topic)):
        if limit is not None and k >= limit:
            return
        if first is None:
            first = fr.stamp_ns
        yield (fr.stamp_ns - first) * 1e-9, fr.image


def diagnose_recording(args, *, progress: bool = True):
    """The diagnosis of ``args.recording`` with this command's options: (result dict, Diagnosis,
    frame rate); Diagnosis and rate are None for a moving target (per-frame residual diagnosis).
    Used by ``run`` and ``batch``."""
    from tqdm import tqdm

    from ..bag import open_bag
    from ..gap.baseline import make_baseline
    from ..gap.diagnose import diagnose
    from ..gap.measure import measure

    if args.replicas < 3:
        raise CliError(f"--replicas must be >= 3, got {args.replicas}")
    if args.blocks is not None and args.blocks < 2:
        raise CliError(f"--blocks must be >= 2, got {args.blocks}")
    target = load_target(args.target)
    bag = open_bag(args.recording)
    camera = bag.camera_info()
    t0 = time.time()
    bar = tqdm(desc="measure recording", unit="frame", file=sys.stderr, leave=False, disable=not progress)
    try:
        rec = measure(_frames(bag, args.image_topic, args.max_frames), target, estimator=args.estimator,
                      polarity=args.polarity, progress=lambda n: bar.update(1))
        moving = rec.moving
    except RecordingError as err:
        if "too few frames" not in str(err):
            raise
        moving = True
    bar.close()
    if moving:
        from ..gap.moving import diagnose_moving
        say = (lambda s: print(f"gap: {s}", file=sys.stderr)) if progress else (lambda s: None)
        say("the target moves (or is seen intermittently): per-frame residual diagnosis")
        res = diagnose_moving(_frames(bag, args.image_topic, args.max_frames), target, camera,
                              estimator=args.estimator, polarity=args.polarity, seed=args.seed,
                              progress=say)
        return res, None, None
    baseline = make_baseline(rec, camera, target)
    steps = tqdm(desc="gap", unit="step", file=sys.stderr, leave=False, disable=not progress)

    def prog(s):
        steps.set_postfix_str(s)
        steps.update(1)
    d = diagnose(rec, baseline, camera, target, replicas=args.replicas, n_blocks=args.blocks, seed=args.seed,
                 progress=prog)
    steps.close()
    out = d.to_dict()
    out["runtime_s"] = time.time() - t0
    out["n_frames"] = rec.n_frames
    return out, d, rec.fps


def run(args) -> int:
    if args.summary:
        from ..gap.paper import summary_gap
        res = summary_gap(args.summary, estimator=args.estimator, seed=args.seed,
                          progress=lambda s: print(f"gap: {s}", file=sys.stderr))
        if args.json:
            write_json(args.json, res)
        for line in res["conclusions"]:
            print(line)
        return 0
    if not args.recording:
        raise CliError("give a RECORDING (or --summary PAPER.yaml)")
    out, d, fps = diagnose_recording(args)
    if d is None:
        if args.json:
            write_json(args.json, out)
        for line in out["conclusions"]:
            print(line)
        return 0
    if args.json:
        write_json(args.json, out)
    if args.report:
        from ..gap.report import write_report
        p = write_report(out, d.stats, args.report, fps=fps)
        print(f"report: {p}")
    print(f"gap {d.gap:.3g} (floor {d.floor:.3g}) -> {d.gap_after:.3g} with "
          f"{', '.join(d.diagnosis) or 'nothing added'}; held out ({d.heldout['split']}): "
          f"{d.heldout['gap_before']:.3g} -> {d.heldout['gap_after']:.3g}; unexplained: {d.unexplained}")
    for w in d.where[:6]:
        print(f"  where: {w['words']} [{w['stage'] or 'ok'}]")
    for e in d.effects[:4]:
        print(f"  effect {e.name}: gap {e.gap_before:.3g} -> {e.gap_after:.3g}, held out "
              f"{e.heldout_gap_before:.3g} -> {e.heldout_gap_after:.3g} {e.params}")
    for c in d.confounders:
        print(f"  confounder: {c}")
    return 0
