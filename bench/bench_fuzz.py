"""Fuzz campaigns: every outcome classified, failures counted (issue 19).

Outcomes: ``clean`` (a one-line error), ``handled`` (result identical to the undamaged
input's, or the node counted and reported a rejection), ``partial`` (a result with a
warning or note), ``traceback`` (any other exception, or an error of several lines),
``hang`` (over the time limit), ``leak`` (node RSS over +10 %), ``silent`` (a result
different from the undamaged input's, without a word). The last four are failures. The node's
worst frame is judged on its CPU time (``worst_frame_cpu_ms``) against ``frame_budget_s``; the wall
time beside it includes the time a loaded machine made the frame wait for a core.

    .venv/bin/python bench/bench_fuzz.py [--recordings 1000] [--heavy 100] [--node-images 10000]
        [--targets 300] [--images 100] [--seed 1] [--only recordings,targets,images,node]

The test suite runs the same campaigns small (test/test_fuzz.py, seeded, < 3 min).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import random
import resource
import signal
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

FAILURES = ("traceback", "hang", "leak", "silent")


class Hang(Exception):
    pass


@contextlib.contextmanager
def time_limit(seconds: float):
    """SIGALRM after ``seconds`` (interrupts Python code, the main thread only)."""
    def on_alarm(signum, frame):
        raise Hang()
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_cli(argv, limit_s: float = 60.0):
    """(rc or 'hang'/'traceback', stderr text, exception) of ``vps_analysis`` in-process."""
    from vps_analysis.cli import main

    err = io.StringIO()
    try:
        with time_limit(limit_s), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
                warnings.catch_warnings():
            warnings.simplefilter("default")
            rc = main(argv)
        return rc, err.getvalue(), None
    except Hang:
        return "hang", err.getvalue(), None
    except SystemExit as exc:
        return int(exc.code or 0), err.getvalue(), None
    except BaseException as exc:  # noqa: BLE001 - the point of the campaign
        return "traceback", err.getvalue(), exc


def _said(data) -> bool:
    """The command's JSON says the input was damaged (truncated, warnings, notes, skipped)."""
    if not isinstance(data, dict):
        return False
    return bool(data.get("truncated") or data.get("warnings") or data.get("notes") or data.get("skipped_chunks"))


def _classify_cli(rc, err, same: bool | None, data=None) -> str:
    err = err.replace("\r", "\n")        # tqdm redraws with \r: its bar and an ERROR share a line
    for tag in ("ERROR:", "WARNING:", "NOTE:"):   # ... or a bar left without its final \r
        err = err.replace(tag, "\n" + tag)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("gap:", "measure", "pose:"))
             and "frame/s" not in ln and "it/s" not in ln]
    if rc in ("hang", "traceback"):
        return rc
    if "Traceback" in err:
        return "traceback"
    if rc != 0:
        errs = [ln for ln in lines if ln.startswith("ERROR:")]
        return "clean" if errs and len([ln for ln in lines if not ln.startswith(("WARNING:", "NOTE:"))]) <= 1 \
            else "traceback"
    if same:
        return "handled"
    return "partial" if any(ln.startswith(("WARNING:", "NOTE:")) for ln in lines) or _said(data) else "silent"


# ---- recordings -------------------------------------------------------------------------
def corrupt(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """One damaged copy: truncation, bit flips, a huge length field, zeroed bytes."""
    kind = ("truncate", "flip", "flips", "length", "zeros")[int(rng.integers(5))]
    d = bytearray(data)
    n = len(d)
    if kind == "truncate":
        return bytes(d[: int(rng.integers(8, n))]), kind
    if kind == "flip":
        p = int(rng.integers(8, n))
        d[p] ^= 1 << int(rng.integers(8))
    elif kind == "flips":
        for p in rng.integers(8, n, int(rng.integers(2, 20))):
            d[int(p)] ^= 1 << int(rng.integers(8))
    elif kind == "length":
        p = int(rng.integers(9, n - 8))
        d[p: p + 8] = int(rng.choice([2 ** 63 - 1, 2 ** 40, n * 10, 0xFFFFFFFF])).to_bytes(8, "little")
    else:
        p = int(rng.integers(8, n - 64))
        d[p: p + int(rng.integers(1, 64))] = b"\0" * len(d[p: p + int(rng.integers(1, 64))])
    return bytes(d), kind


def malformed_metadata(rng: np.random.Generator) -> str:
    import yaml

    choices = [["a", "list"], "a string", 42, None, {"rosbag2_bagfile_information": 7},
               {"rosbag2_bagfile_information": {"relative_file_paths": [1, 2]}},
               {"rosbag2_bagfile_information": {"relative_file_paths": ["../../x.mcap"]}},
               {"rosbag2_bagfile_information": {"relative_file_paths": ["/etc/passwd.mcap"]}},
               {"rosbag2_bagfile_information": {"storage_identifier": {"a": 1}}},
               {"rosbag2_bagfile_information": {"relative_file_paths": "bag_0.mcap"}}]
    c = choices[int(rng.integers(len(choices)))]
    text = yaml.safe_dump(c)
    if rng.random() < 0.2:
        text = "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n" \
               "c: &c [*b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c]\n" \
               "e: &e [*d, *d, *d, *d, *d, *d, *d, *d]\nf: [*e, *e, *e, *e, *e, *e, *e, *e]\n"
    return text


def _pose_json(path: Path, rec, extra=()) -> tuple:
    out = path.with_suffix(".json")
    rc, err, exc = run_cli(["pose", str(rec), "--json", str(out), "--block-size", "4", *extra])
    data = json.loads(out.read_text()) if rc == 0 and out.exists() else None
    if out.exists():
        out.unlink()
    return rc, err, exc, data


def _rep_json(path: Path, rec) -> tuple:
    out = path.with_suffix(".rep.json")
    rc, err, exc = run_cli(["repeatability", str(rec), "--json", str(out), "--estimator", "weighted",
                            "--max-lag", "5", "--block-size", "4"])
    data = json.loads(out.read_text()) if rc == 0 and out.exists() else None
    if out.exists():
        out.unlink()
    return rc, err, exc, data


def recordings_campaign(n: int, heavy: int, seed: int, workdir: Path, frames: int = 12, log=print) -> dict:
    """``n`` damaged recordings through pose and repeatability, ``heavy`` of them also
    through report and gap (short settings), plus malformed rosbag2 metadata."""
    from vps_analysis.cli import main

    src = workdir / "src.mcap"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main(["simulate", "--preset", "camera_sync", "--frames", str(frames), "--seed", "1", "--out", str(src)])
    data = src.read_bytes()
    ref_pose = _pose_json(workdir / "ref", src)[3]
    ref_rep = _rep_json(workdir / "ref", src)[3]
    rng = np.random.default_rng(seed)
    counts = {c: Counter() for c in ("pose", "repeatability", "report", "gap", "metadata")}
    examples = {}
    bad = workdir / "bad.mcap"
    for k in range(n):
        blob, kind = corrupt(data, rng)
        bad.write_bytes(blob)
        for cmd, fn, ref in (("pose", _pose_json, ref_pose), ("repeatability", _rep_json, ref_rep)):
            rc, err, exc, out = fn(workdir / "o", bad)
            same = out is not None and _same(out, ref)
            c = _classify_cli(rc, err, same, out)
            counts[cmd][c] += 1
            if c in FAILURES and (cmd, c) not in examples:
                examples[(cmd, c)] = f"{kind} #{k}: {type(exc).__name__ if exc else ''} {err[-400:]}"
        if k < heavy:
            for cmd, argv in (("report", ["report", str(bad), "--out", str(workdir / "rep"), "--max-lag", "5",
                                          "--block-size", "4", "--noise-frames", "4"]),
                              ("gap", ["gap", str(bad), "--replicas", "3", "--max-frames", str(frames)])):
                rc, err, exc = run_cli(argv, 60.0)
                c = _classify_cli(rc, err, None if rc != 0 else True)
                counts[cmd][c] += 1
                if c in FAILURES and (cmd, c) not in examples:
                    examples[(cmd, c)] = f"{kind} #{k}: {type(exc).__name__ if exc else ''} {err[-400:]}"
        if (k + 1) % 50 == 0:
            log(f"recordings: {k + 1}/{n} " + "; ".join(f"{c}: {dict(v)}" for c, v in counts.items() if v))
    d = workdir / "bagdir"
    d.mkdir(exist_ok=True)
    (d / "bag_0.mcap").write_bytes(data)
    (workdir / "x.mcap").write_bytes(data)
    for _ in range(max(20, n // 10)):
        (d / "metadata.yaml").write_text(malformed_metadata(rng))
        rc, err, exc, out = _pose_json(workdir / "m", d)
        c = _classify_cli(rc, err, out is not None and _same(out, ref_pose))
        counts["metadata"][c] += 1
        if c in FAILURES:
            examples[("metadata", c)] = err[-300:]
    return {"counts": {k: dict(v) for k, v in counts.items()}, "examples": {f"{a}/{b}": v for (a, b), v
                                                                           in examples.items()}}


def _same(a, b) -> bool:
    if a is None or b is None:
        return False
    for key in ("recording", "notes", "skipped_chunks", "source", "truncated", "runtime_s"):
        a = {k: v for k, v in a.items() if k != key}
        b = {k: v for k, v in b.items() if k != key}
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


# ---- target files ------------------------------------------------------------------------
def target_texts(rng: np.random.Generator):
    from vps_centroid.sim.fuzz import noise_image  # noqa: F401 - same seeded style

    good = "rows: 6\ncols: 6\npitch: 0.025\nradius: 0.0094\n"
    k = int(rng.integers(10))
    if k == 0:
        lvl = int(rng.integers(3, 9))
        lines = ["l0: &l0 [x, x, x, x, x, x, x, x, x, x]"] + [
            f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, lvl)]
        return ("\n".join(lines) + f"\nrows: *l{lvl - 1}\ncols: 6\npitch: 0.025\nradius: 0.0094\n").encode()
    if k == 1:
        return good.encode(str(rng.choice(["utf-16", "utf-16-le", "utf-32", "latin-1", "utf-8-sig"])))
    if k == 2:
        return good.replace("6\ncols", str(rng.choice(["100000", "1e26", "1.0e+26", "-1", "0", "true", "'6'",
                                                       "[6]", "{a: 1}", "!!python/none ''", "6.5"]))
                            + "\ncols").encode()
    if k == 3:
        return good.replace("0.025", str(rng.choice(["1.0e+308", ".inf", ".nan", "-0.025", "0", "1e-30",
                                                     "!!binary AAAA"]))).encode()
    if k == 4:
        return rng.integers(0, 256, int(rng.integers(1, 4000)), dtype=np.uint8).tobytes()
    if k == 5:
        return ("[" * int(rng.integers(10, 3000))).encode()
    if k == 6:
        return good.replace("rows: 6", "rows: !!python/object/apply:os.getpid []").encode()
    if k == 7:
        return (good + "polarity: " + str(rng.choice(["'x'", "[1]", "1", "null"])) + "\n").encode()
    if k == 8:
        b = bytearray(good.encode())
        b[int(rng.integers(len(b)))] = int(rng.integers(256))
        return bytes(b)
    return good.encode()


def targets_campaign(n: int, seed: int, workdir: Path) -> dict:
    from vps_centroid.errors import VpsError
    from vps_centroid.target import load_target

    rng = np.random.default_rng(seed)
    counts, examples = Counter(), {}
    p = workdir / "t.yaml"
    cases = [(None, "/dev/zero"), (None, "/dev/null"), (None, str(workdir))]
    fifo = workdir / "fifo.yaml"
    if not fifo.exists():
        os.mkfifo(fifo)
    cases.append((None, str(fifo)))
    cases += [(target_texts(rng), str(p)) for _ in range(n)]
    for blob, path in cases:
        if blob is not None:
            p.write_bytes(blob)
        try:
            with time_limit(10.0):
                load_target(path)
            counts["handled"] += 1
        except Hang:
            counts["hang"] += 1
            examples["hang"] = repr(blob[:80]) if blob else path
        except VpsError as exc:
            one = "\n" not in str(exc) and len(str(exc)) < 500
            counts["clean" if one else "traceback"] += 1
            if not one:
                examples["long"] = str(exc)[:200]
        except BaseException as exc:  # noqa: BLE001
            counts["traceback"] += 1
            examples[type(exc).__name__] = repr(blob[:80]) if blob else path
    return {"counts": dict(counts), "examples": examples}


# ---- image files -------------------------------------------------------------------------
def images_campaign(n: int, seed: int, workdir: Path) -> dict:
    import struct
    import zlib

    import cv2

    from vps_centroid.errors import VpsError
    from vps_centroid.image import read_image_file

    rng = np.random.default_rng(seed)
    counts, examples = Counter(), {}

    def png_header(w, h):
        ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
        return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + ihdr + \
            struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    good = workdir / "good.png"
    cv2.imwrite(str(good), (rng.integers(0, 256, (60, 80))).astype(np.uint8))
    gbytes = good.read_bytes()
    paths = []
    for k in range(n):
        p = workdir / f"img{k % 7}.bin"
        kind = k % 7
        if kind == 0:
            p.write_bytes(png_header(int(rng.integers(50000, 10 ** 6)), int(rng.integers(50000, 10 ** 6))))
        elif kind == 1:
            p.write_bytes(b"")
        elif kind == 2:
            b = bytearray(gbytes)
            for q in rng.integers(0, len(b), int(rng.integers(1, 10))):
                b[int(q)] ^= 0xFF
            p.write_bytes(bytes(b))
        elif kind == 3:
            p.write_bytes(gbytes[: int(rng.integers(1, len(gbytes)))])
        elif kind == 4:
            cv2.imwritemulti(str(p.with_suffix(".tiff")), [np.zeros((4, 4), np.uint8)] * int(rng.integers(1, 4)))
            p = p.with_suffix(".tiff")
        elif kind == 5:
            p = workdir
        else:
            p.write_bytes(rng.integers(0, 256, int(rng.integers(1, 2000)), dtype=np.uint8).tobytes())
        paths.append(p)
    paths += [Path("/dev/zero"), Path("/dev/null")]
    fifo = workdir / "fifo.png"
    if not fifo.exists():
        os.mkfifo(fifo)
    paths.append(fifo)
    link = workdir / "dangling.png"
    if not link.is_symlink():
        link.symlink_to(workdir / "nothing")
    paths.append(link)
    for p in paths:
        try:
            with time_limit(10.0):
                read_image_file(p)
            counts["handled"] += 1
        except Hang:
            counts["hang"] += 1
            examples["hang"] = str(p)
        except VpsError as exc:
            counts["clean" if "\n" not in str(exc) else "traceback"] += 1
        except BaseException as exc:  # noqa: BLE001
            counts["traceback"] += 1
            examples[type(exc).__name__] = f"{p}: {exc}"
    return {"counts": dict(counts), "examples": examples}


# ---- the node (in-process: the node's own frame handler) -----------------------------------
def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def node_campaign(n: int, seed: int, every_valid: int = 10, log=print) -> dict:
    import rclpy
    from sensor_msgs.msg import Image

    from vps_centroid.ros import convert, memory
    from vps_centroid.ros.centroid_node import CentroidNode
    from vps_centroid.sim import Scene, Simulator
    from vps_centroid.sim.fuzz import garbage_image_fields, noise_image, random_discs_image

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "29")))
    node = CentroidNode(context=ctx)
    node.close()                                  # frames are handed to _process directly
    scene = Scene.stationary(radius_px=15.0)
    frame = next(Simulator(scene, seed=0).run(1))
    info = convert.camera_info_msg(scene.camera, 0, "camera")
    node._on_camera_info(info)
    captured = []
    node.pub_centroids.publish = lambda m: captured.append(m)

    abandoned = [0]

    def valid(stamp):
        msg = convert.image_msg_from_gray(frame.image, stamp, "camera")
        captured.clear()
        over = node.stats.over_budget
        node._process(msg)
        if node.stats.over_budget > over:
            abandoned[0] += 1                     # past frame_budget_s (machine load): no centroids
            return "abandoned"
        c = convert.centroids_from_pointcloud2(captured[-1]) if captured else None
        return c

    def fuzz_message(rng, stamp):
        r = rng.random()
        if r < 0.5:
            g = garbage_image_fields(rng)
            kind = g.pop("kind")
            msg = Image(width=g["width"], height=g["height"], encoding=g["encoding"], step=g["step"],
                        is_bigendian=g["is_bigendian"])
            msg.data = g["data"]
        else:
            kind = "discs" if r < 0.75 else "noise"
            img = (random_discs_image if kind == "discs" else noise_image)(rng, (480, 640))
            msg = convert.image_msg_from_gray(img, stamp, "camera")
        msg.header.stamp = convert.time_msg(stamp)
        return kind, msg

    rng = np.random.default_rng(seed)
    stamp = 10 ** 9
    ref = next((r for r in (valid(stamp) for _ in range(5)) if not isinstance(r, str)), None)
    # warm up on every kind of input (its own seed), so that "before" holds the working set of
    # each code path; a leak is what grows with the campaign's length after that
    warm = np.random.default_rng(seed + 10 ** 6)
    for k in range(100):
        node._process(fuzz_message(warm, stamp)[1])
        if k % 5 == 0:
            valid(stamp)
    abandoned[0] = 0

    def diagnostics():
        # what the node's diagnostics timer does every diagnostics_period_s (the executor is
        # not spun here): publish, and hand free heap back (vps_centroid/ros/memory.py)
        memory._last = 0.0
        node._publish_diagnostics()

    diagnostics()
    rss0 = rss_mb()
    counts, worst_ms, worst_kind, diffs, exc_examples = Counter(), 0.0, "", 0, {}
    worst_cpu_ms = 0.0
    for k in range(n):
        stamp += int(rng.choice([66_666_667, -5 * 10 ** 9, 2 ** 62, 0, 1])) if rng.random() < 0.05 else 66_666_667
        stamp = max(stamp, 0) % (2 ** 62)
        kind, msg = fuzz_message(rng, stamp)
        before = node.stats.processed + node.stats.rejected_images
        t, c = time.perf_counter(), time.thread_time()
        try:
            node._process(msg)
            handled = node.stats.processed + node.stats.rejected_images > before
            counts["handled" if handled else "silent"] += 1
        except BaseException as exc:  # noqa: BLE001
            counts["traceback"] += 1
            exc_examples.setdefault(kind, f"{type(exc).__name__}: {exc}"[:200])
        ms = (time.perf_counter() - t) * 1e3
        worst_cpu_ms = max(worst_cpu_ms, (time.thread_time() - c) * 1e3)
        if ms > worst_ms:
            worst_ms, worst_kind = ms, kind
        if k % every_valid == 0:
            diagnostics()                         # ~1 s of a 10 frames/s stream
            c = valid(stamp + 1)
            if isinstance(c, str):
                pass                              # abandoned over the budget: counted apart
            elif c is None or ref is None or not (np.array_equal(c.ids, ref.ids)
                                                  and np.max(np.abs(c.xy - ref.xy)) <= 1e-9):
                diffs += 1
        if (k + 1) % 250 == 0:
            log(f"node: {k + 1}/{n} {dict(counts)} worst {worst_ms:.0f} ms ({worst_kind}), RSS {rss_mb():.0f} MB")
    diagnostics()
    rss1 = rss_mb()
    diag = dict(node.diagnostic_status().values)
    budget = float(node.get_parameter("frame_budget_s").value)
    node.destroy_node()
    ctx.try_shutdown()
    return {"counts": dict(counts), "valid_frames_different": diffs, "valid_frames_checked": n // every_valid + 1,
            "valid_frames_abandoned_over_budget": abandoned[0], "rss_before_mb": rss0, "rss_after_mb": rss1,
            "rss_change": rss1 / rss0 - 1, "worst_frame_ms": worst_ms, "worst_frame_cpu_ms": worst_cpu_ms, "worst_kind": worst_kind,
            "budget_s": budget, "frames_missing_stamps": diag.get("frames_missing_stamps"),
            "stamp_jumps": diag.get("stamp_jumps"), "frames_over_budget": diag.get("frames_over_budget"),
            "examples": exc_examples, "leak": rss1 > 1.1 * rss0}


# ---- false poses -----------------------------------------------------------------------------
def false_poses(n: int, seed: int) -> dict:
    from vps_centroid.extract import extract
    from vps_centroid.pose import PoseTracker
    from vps_centroid.sim.fuzz import noise_image, random_discs_image
    from vps_centroid.sim.scene import camera_for_radius
    from vps_centroid.target import load_target

    t = load_target()
    cam = camera_for_radius(15, t)
    out = {}
    for name, make in (("random_discs", random_discs_image), ("noise", noise_image)):
        rng = np.random.default_rng(seed)
        out[name] = sum(bool(PoseTracker(t, cam).process(extract(make(rng, (480, 640)))).estimate)
                        for _ in range(n))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recordings", type=int, default=1000)
    p.add_argument("--heavy", type=int, default=100)
    p.add_argument("--node-images", type=int, default=10000)
    p.add_argument("--targets", type=int, default=300)
    p.add_argument("--images", type=int, default=100)
    p.add_argument("--false-poses", type=int, default=200)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--only", default="targets,images,false,node,recordings")
    p.add_argument("--json", metavar="F")
    args = p.parse_args(argv)
    only = set(args.only.split(","))
    os.environ.setdefault("MPLBACKEND", "Agg")
    res = {"load": os.getloadavg()}
    t0 = time.time()

    def log(s):
        print(f"[{time.time() - t0:6.0f} s] {s}", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if "targets" in only:
            res["targets"] = targets_campaign(args.targets, args.seed, tmp)
            log(f"targets {res['targets']}")
        if "images" in only:
            res["images"] = images_campaign(args.images, args.seed, tmp)
            log(f"images {res['images']}")
        if "false" in only:
            res["false_poses"] = false_poses(args.false_poses, args.seed)
            log(f"false poses of {args.false_poses}: {res['false_poses']}")
        if "node" in only:
            res["node"] = node_campaign(args.node_images, args.seed, log=log)
            log(f"node {res['node']}")
        if "recordings" in only:
            res["recordings"] = recordings_campaign(args.recordings, args.heavy, args.seed, tmp, log=log)
            log(f"recordings {res['recordings']}")
    res["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    res["load_after"] = os.getloadavg()
    text = json.dumps(res, indent=2, default=str)
    print(text)
    if args.json:
        Path(args.json).write_text(text)
    fails = 0
    for key in ("targets", "images"):
        fails += sum(res.get(key, {}).get("counts", {}).get(f, 0) for f in FAILURES)
    for v in res.get("recordings", {}).get("counts", {}).values():
        fails += sum(v.get(f, 0) for f in FAILURES)
    if "node" in res:
        fails += res["node"]["counts"].get("traceback", 0) + res["node"]["valid_frames_different"] + \
            res["node"]["leak"] + (res["node"]["worst_frame_cpu_ms"] > 1e3 * res["node"]["budget_s"])
    return 1 if fails else 0


if __name__ == "__main__":
    random.seed(0)
    raise SystemExit(main())
