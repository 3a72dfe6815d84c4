"""``vps_analysis gap RECORDING --target T.yaml``: sim-to-real gap diagnosis.

Also ``vps_analysis gap --summary bags/paper_measurements.yaml``: the same questions asked
of published summary statistics (fit some numbers, predict the others).
"""
from __future__ import annotations

import sys
import time

from vps_centroid.errors import ParameterError, RecordingError
from vps_centroid.extract import ESTIMATORS
from vps_centroid.target import load_target

from ..cli import CliError, write_json
from ._recording import add_salvage_option, print_notes, salvage_of

#: frames per time block the diagnosis needs (its block bootstrap resamples runs of 8 frames)
MIN_FRAMES_PER_BLOCK = 8

NAME = "gap"
HELP = "diagnose the sim-to-real gap of a recording: where, which catalogue effect, how far (held out)"


def _description() -> str:
    from ..gap.limits import help_text
    return (HELP + ".\n\nThe verdict (first line of the output, the JSON's 'verdict' and 'verdict_text', the "
            "report's first line) is one of:\n  explained, partly explained, no gap, unexplained, cannot tell "
            "(with the length that would do).\n\n" + help_text())


DESCRIPTION = _description()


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
    p.add_argument("--baseline-preset", metavar="NAME",
                   help="simulate the baseline with this preset's effect chain (default ideal: the recording's "
                        "scene with its measured gray noise, nothing else); a recording of preset P against "
                        "--baseline-preset P gives 'no gap'")
    p.add_argument("--baseline", metavar="SIM.yaml",
                   help="the baseline as a simulate configuration: preset, effects (NAME:param=value strings "
                        "or {NAME: {param: value}}), scene (plate_level, circle_level, blur_px)")
    p.add_argument("--summary", metavar="PAPER.yaml",
                   help="summary-statistics mode: published numbers instead of a recording")
    p.add_argument("--json", metavar="F", help="write the result as JSON ('-' for stdout)")
    p.add_argument("--report", metavar="DIR", help="write gap.md / gap.html with figures into DIR")
    add_salvage_option(p)


def cli_lines(d, out: dict) -> list[str]:
    """What the command prints for a stationary recording's :class:`Diagnosis` ``d`` (its
    ``to_dict()`` is ``out``): the verdict line first, then the numbers it rests on."""
    h = d.heldout
    lines = [verdict_line(out),
             f"  gap {d.gap:.3g} (floor {d.floor:.3g}) -> {d.gap_after:.3g} with "
             f"{', '.join(d.diagnosis) or 'nothing added'}; held out ({h['split']}): "
             f"{h['gap_before']:.3g} -> {h['gap_after']:.3g} (floor {h['floor']:.3g})"]
    lines += [f"  where: {w['words']} [{w['stage'] or 'ok'}]" for w in d.where[:6]]
    lines += [f"  effect {e.name}: gap {e.gap_before:.3g} -> {e.gap_after:.3g}, held out "
              f"{e.heldout_gap_before:.3g} -> {e.heldout_gap_after:.3g} {e.params}" for e in d.effects[:4]]
    lines += [f"  cannot tell: {c['reason']}" for c in d.cannot_tell[1:]]
    lines += [f"  confounder: {c}" for c in d.confounders]
    return lines


def verdict_line(d: dict) -> str:
    """The CLI's verdict line (the JSON's ``verdict_text``, as gap.md states it)."""
    return f"verdict: {d['verdict_text']}"


def baseline_options(preset: str | None, config: str | None) -> dict:
    """Keyword arguments of :func:`vps_analysis.gap.baseline.make_baseline` for
    ``--baseline-preset`` / ``--baseline`` (one ``ERROR:`` line on bad input)."""
    from vps_centroid.sim.build import build_effects

    if preset and config:
        raise CliError("give --baseline-preset or --baseline, not both")
    if not (preset or config):
        return {}
    scene = {}
    if config:
        from pathlib import Path

        import yaml
        try:
            cfg = yaml.safe_load(Path(config).read_text()) or {}
        except OSError as exc:
            raise CliError(f"cannot read --baseline {config}: {exc.strerror}") from None
        except yaml.YAMLError as exc:
            raise CliError(f"--baseline {config} is not YAML: {str(exc).splitlines()[0]}") from None
        if not isinstance(cfg, dict):
            raise CliError(f"--baseline {config}: expected a mapping with preset / effects / scene")
        bad = set(cfg) - {"preset", "effects", "scene"}
        if bad:
            raise CliError(f"--baseline {config}: unknown keys {sorted(bad)} (known: preset, effects, scene)")
        preset = cfg.get("preset", "ideal")
        eff = cfg.get("effects") or []
        if isinstance(eff, dict):
            def spec(n, p):
                if p is False or (isinstance(p, str) and p.strip().lower() == "off"):     # YAML reads off as False
                    return f"{n}:off"
                if isinstance(p, dict):
                    return f"{n}:" + ",".join(f"{k}={v}" for k, v in p.items())
                if p in (None, True):
                    return n
                raise CliError(f"--baseline {config}: effect {n}: expected a mapping of parameters or 'off'")
            eff = [spec(n, p) for n, p in eff.items()]
        scene = cfg.get("scene") or {}
        bad = set(scene) - {"plate_level", "circle_level", "blur_px"}
        if bad:
            raise CliError(f"--baseline {config}: scene keys {sorted(bad)} are the recording's own "
                           f"(known: plate_level, circle_level, blur_px)")
    else:
        eff = []
    try:
        effects = build_effects(preset, [str(e) for e in eff])
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    name = preset + (f" + {len(eff)} effect change(s)" if eff else "")
    return {"effects": effects, "name": name, **{k: float(v) for k, v in scene.items()}}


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
    bag = open_bag(args.recording, salvage=salvage_of(args))
    camera = bag.camera_info()
    print_notes(bag)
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
        if args.baseline_preset or args.baseline:
            raise CliError("--baseline-preset / --baseline need a stationary target (this recording moves)")
        say = (lambda s: print(f"gap: {s}", file=sys.stderr)) if progress else (lambda s: None)
        say("the target moves (or is seen intermittently): per-frame residual diagnosis")
        res = diagnose_moving(_frames(bag, args.image_topic, args.max_frames), target, camera,
                              estimator=args.estimator, polarity=args.polarity, seed=args.seed,
                              progress=say)
        return res, None, None
    need = MIN_FRAMES_PER_BLOCK * (args.blocks or 2)
    if rec.n_frames < need:
        raise CliError(f"{args.recording}: {rec.n_frames} frame(s); the gap diagnosis needs at least {need} "
                       f"({MIN_FRAMES_PER_BLOCK} per time block, {args.blocks or 2} blocks)")
    baseline = make_baseline(rec, camera, target, **baseline_options(args.baseline_preset, args.baseline))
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
        if args.report:
            from ..gap.report import write_moving_report
            print(f"report: {write_moving_report(out, args.report)}")
        for line in out["conclusions"]:
            print(line)
        return 0
    if args.json:
        write_json(args.json, out)
    if args.report:
        from ..gap.report import write_report
        p = write_report(out, d.stats, args.report, fps=fps)
        print(f"report: {p}")
    for line in cli_lines(d, out):
        print(line)
    return 0
