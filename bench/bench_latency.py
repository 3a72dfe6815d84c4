"""Latency and throughput of image topics between processes: the limit a node can reach.

A source (this process) publishes mono8 images on ``camera/image_raw`` at a set rate with
the publish time as header stamp; a node in another process answers each image on
``centroids`` (a PointCloud2 with the image's header); this process stamps the answer's
arrival. Latency = arrival - image stamp (one clock: same machine). The node under test
is a bare rclpy echo node (``--node echo``: the transport limit) and, when it exists,
``centroid_node`` (``--node centroid``), measured in the same run.

Prints, per stream (resolution x rate) x Fast DDS profile, for each node in the same run:
frames sent, answers received (and the fraction answered), throughput (answers/s), p50, p99
and max latency (ms), and the node process's CPU time per answered frame (ms, from
/proc/PID/stat over the measured run), then the ratio of centroid_node's p99 to echo's.
No pass/fail: numbers to compare with each other.

    .venv/bin/python bench/bench_latency.py                  # short: VGA 60/200, 1080p 60, SHM, both nodes
    .venv/bin/python bench/bench_latency.py --all            # every size x 15/30/60/200 fps x both profiles
    .venv/bin/python bench/bench_latency.py --streams 1080p@60 --profiles shm --seconds 10
    .venv/bin/python bench/bench_latency.py --overload [--seconds 20]

The source publishes a rendered 6 x 6 target (radius 15 px at VGA, 30 px at 1080p) and its
CameraInfo with every image, so ``centroid_node`` does its full work (36 centroids, a pose);
the echo node ignores the content. ``--overload`` (centroid_node, 1080p, SHM profile):
first the node's capacity C (answers/s with images sent as fast as it can take them), then
images at 2 C: latency in the first and last third of the run (bounded: no queue grows),
the node's resident memory at the start and end (flat), and the frames the node reports
dropped in /diagnostics against the frames it never answered.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "config" / "fastdds_shm.xml"
SIZES = {"VGA": (480, 640), "1080p": (1080, 1920)}
RATES = (15, 30, 60, 200)
SHORT_STREAMS = ("VGA@60", "VGA@200", "1080p@60")


def run_echo() -> int:
    """The bare echo node: every image -> an empty PointCloud2 with its header."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, PointCloud2

    rclpy.init()
    node = rclpy.create_node("echo")
    pub = node.create_publisher(PointCloud2, "centroids", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def on_image(msg):
        pub.publish(PointCloud2(header=msg.header))

    node.create_subscription(Image, "camera/image_raw", on_image,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    print("ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


def node_command(kind: str) -> tuple[list[str], dict]:
    """The node's command line and its extra environment. ``centroid[ARGS]``: centroid_node with
    ARGS (``--centroid-args``): ``NAME=VALUE`` words go to its environment, the rest after
    ``--ros-args``."""
    if kind == "echo":
        return [sys.executable, str(Path(__file__).resolve()), "--serve-echo"], {}
    if kind == "centroid" or kind.startswith("centroid[") and kind.endswith("]"):
        words = kind[len("centroid["):-1].split() if kind != "centroid" else []
        env = dict(w.split("=", 1) for w in words if "=" in w and ":=" not in w and not w.startswith("-"))
        ros = [w for w in words if not ("=" in w and ":=" not in w and not w.startswith("-"))]
        return [sys.executable, "-m", "vps_centroid.ros.centroid_node", "--ros-args", "-p",
                "diagnostics_period_s:=0.5", *ros], env
    raise SystemExit(f"ERROR: unknown node {kind!r} (echo or centroid)")


def measure(kind: str, size: str, rate_hz: float, seconds: float, shm: bool, *, raw: bool = False) -> dict:
    domain = random.SystemRandom().randint(60, 99)
    command, extra_env = node_command(kind)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if shm:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    # the source/sink process must use the same profile: run it as a child too
    proc = subprocess.Popen(command, env={**env, **extra_env}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sink = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--serve-source", size, str(rate_hz), str(seconds),
         str(proc.pid)], env=env, capture_output=True, text=True, timeout=seconds + 90)
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    if sink.returncode != 0:
        raise SystemExit(f"ERROR: source failed: {sink.stderr.strip().splitlines()[-1:]}")
    res = json.loads(sink.stdout.strip().splitlines()[-1])
    if raw:
        return res
    lat_ms = np.array(res["lat"])
    n = len(lat_ms)
    out = {"sent": int(res["sent"]), "received": n, "rate": n / seconds,
           "p50": float(np.percentile(lat_ms, 50)) if n else float("nan"),
           "p99": float(np.percentile(lat_ms, 99)) if n else float("nan"),
           "max": float(lat_ms.max()) if n else float("nan"),
           "cpu_ms": res.get("cpu_s", float("nan")) / n * 1e3 if n else float("nan"),
           "threads_cpu_ms": {k: v / n * 1e3 for k, v in res.get("threads_cpu_s", {}).items()} if n else {},
           "minor_faults_per_frame": res.get("minor_faults", -1) / n if n else float("nan")}
    stages = where_frames_went(res.get("diag_start", {}), res.get("diag", {}))
    if stages:
        out["stages"] = stages
    return out


STAGES = ("take", "handoff", "convert", "process", "publish")


def where_frames_went(d0: dict, d1: dict) -> dict:
    """centroid_node's own counts between two /diagnostics (the run's first and last): frames
    sent, lost before the node (DDS: a depth-1 reader's sample replaced before the node took it),
    superseded in the node's queue, processed, answered; per stage the mean wall and CPU ms per
    frame (``_Stages`` in centroid_node.py) and the worker's busy fraction. {} without them."""
    if "images_taken" not in d1 or "source_sent" not in d0:
        return {}

    def delta(key, cast=int):
        return cast(d1.get(key, 0)) - cast(d0.get(key, 0))

    sent, taken = delta("source_sent"), delta("images_taken")
    processed = delta("frames_processed")
    out = {"sent": sent, "taken": taken, "lost_before_node": sent - taken,
           "superseded_in_node": delta("frames_dropped_node"), "processed": processed,
           "rejected": delta("images_rejected"), "answered": delta("source_answered"),
           "age_at_take_ms": delta("take_age_ms_total", float) / max(taken, 1)}
    for name in STAGES:
        per = taken if name == "take" else max(processed, 1)
        out[f"{name}_ms"] = delta(f"{name}_ms_total", float) / max(per, 1)
        if name != "handoff":
            out[f"{name}_cpu_ms"] = delta(f"{name}_cpu_ms_total", float) / max(per, 1)
    busy_ms = sum(delta(f"{name}_ms_total", float) for name in ("convert", "process", "publish"))
    window_s = delta("source_time", float)
    out["worker_busy"] = busy_ms / (1e3 * window_s) if window_s > 0 else float("nan")
    return out


def stages_text(st: dict, threads: dict, faults: float = float("nan")) -> str:
    """Two indented lines: where the frames went, and the stages' and threads' ms per frame."""
    n = max(st["sent"], 1)
    lines = [f"    frames: sent {st['sent']}, lost before the node {st['lost_before_node']} "
             f"({st['lost_before_node'] / n:.1%}), superseded in the node {st['superseded_in_node']} "
             f"({st['superseded_in_node'] / n:.1%}), processed {st['processed']}, rejected {st['rejected']}, "
             f"answered {st['answered']}; age when taken {st['age_at_take_ms']:.2f} ms; "
             f"worker busy {st['worker_busy']:.0%} (convert+process+publish wall / window)"]
    parts = []
    for name in STAGES:
        cpu = st.get(f"{name}_cpu_ms")
        parts.append(f"{name} {st[f'{name}_ms']:.2f}" + (f" ({cpu:.2f} cpu)" if cpu is not None else ""))
    lines.append("    ms/frame wall (thread cpu): " + ", ".join(parts) + f"; node's minor page faults per answered "
                 f"frame {faults:.0f}")
    if threads:
        top = sorted(threads.items(), key=lambda kv: -kv[1])[:8]
        lines.append("    node threads (name/tid), cpu ms per answered frame: "
                     + ", ".join(f"{k} {v:.2f}" for k, v in top if v >= 0.05))
    return "\n".join(lines)


def _cpu_s(pid: int) -> float:
    """User + system CPU time (s) of a process so far (its threads included)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _minor_faults(pid: int) -> int:
    """Minor page faults of a process so far (its threads included)."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[7])
    except (OSError, IndexError, ValueError):
        return -1


def _thread_cpu_s(pid: int) -> dict:
    """CPU time (s) of each thread of a process so far, as ``{"name/tid": s}`` (name: ``comm``; a
    thread a named one started without naming it, OpenCV's pool or a Python thread, inherits it)."""
    out: dict = {}
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            out[f"{name}/{task.name}"] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            continue
    return out


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def _target_frame(h: int, w: int):
    """A rendered default target filling the image like a camera would see it, and its camera."""
    from vps_centroid.sim import Scene, Simulator

    scene = Scene.stationary(radius_px=15.0 * h / 480, width=w, height=h)
    return next(Simulator(scene, seed=0).run(1)).image, scene.camera


def run_source(size: str, rate_hz: float, seconds: float, node_pid: int = 0) -> int:
    """Publish images (+ CameraInfo) at rate_hz for seconds (after the node matched); print one
    JSON line: sent count, answer latencies (ms) and arrival times (s), the node's RSS (kB)
    sampled every 0.5 s, and the last /diagnostics values (centroid_node only)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image, PointCloud2

    from vps_centroid.ros.convert import camera_info_msg

    rclpy.init()
    node = rclpy.create_node("bench_source")
    pub = node.create_publisher(Image, "camera/image_raw", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    info_pub = node.create_publisher(CameraInfo, "camera/camera_info",
                                     QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    lat: list[float] = []
    arrival: list[float] = []
    diag: dict = {}
    t_run = [time.monotonic()]

    totals = {"sent": 0, "answered": 0}     # over all phases: the counts at each /diagnostics

    def on_answer(msg):
        st = msg.header.stamp
        lat.append((time.time_ns() - (st.sec * 1_000_000_000 + st.nanosec)) / 1e6)
        arrival.append(time.monotonic() - t_run[0])
        totals["answered"] += 1

    def on_diag(msg):
        for status in msg.status:
            if "centroid_node" in status.name:
                diag.clear()
                diag.update({kv.key: kv.value for kv in status.values})
                diag.update({"source_sent": totals["sent"], "source_answered": totals["answered"],
                             "source_time": time.monotonic()})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)

    sub = node.create_subscription(PointCloud2, "centroids", on_answer,
                                   QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    end = time.monotonic() + 30
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    h, w = SIZES[size]
    image, camera = _target_frame(h, w)
    msg = Image(height=h, width=w, encoding="mono8", step=w)
    msg.data = image.tobytes()
    info = camera_info_msg(camera, 0, "camera")
    rss: list[int] = []
    next_rss = 0.0
    # warm-up, not counted: one second after the node's first answer (a node still importing
    # when its subscription matched would otherwise be measured starting up), at most 60 s
    period = 1.0 / rate_hz
    sent = 0
    for phase, duration in (("start", 60.0), ("warm", 1.0), ("run", seconds)):
        if phase == "run":
            lat.clear()
            arrival.clear()
            sent = 0
            t_run[0] = time.monotonic()
            diag_start = dict(diag)
            cpu0 = _cpu_s(node_pid) if node_pid else float("nan")
            threads0 = _thread_cpu_s(node_pid) if node_pid else {}
            faults0 = _minor_faults(node_pid) if node_pid else -1
        t_next = time.monotonic()
        t_end = t_next + duration
        while time.monotonic() < t_end and not (phase == "start" and lat):
            now_ns = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
            info.header.stamp = msg.header.stamp
            info_pub.publish(info)
            pub.publish(msg)
            sent += 1
            totals["sent"] += 1
            if phase == "run" and node_pid and time.monotonic() >= next_rss:
                rss.append(_rss_kb(node_pid))
                next_rss = time.monotonic() + 0.5
            t_next += period
            while time.monotonic() < t_next:
                ex.spin_once(timeout_sec=max(0.0, t_next - time.monotonic()))
    t_end = time.monotonic() + 1.2          # the last answers and one more /diagnostics
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    cpu = (_cpu_s(node_pid) - cpu0) if node_pid else float("nan")
    threads1 = _thread_cpu_s(node_pid) if node_pid else {}
    faults = _minor_faults(node_pid) - faults0 if node_pid else -1
    threads = {k: round(v - threads0.get(k, 0.0), 3) for k, v in threads1.items() if v - threads0.get(k, 0.0) > 0}
    print(json.dumps({"sent": sent, "cpu_s": cpu, "threads_cpu_s": threads, "minor_faults": faults, "lat": [round(v, 3) for v in lat],
                      "arrival": [round(v, 4) for v in arrival],
                      "rss_kb": rss, "diag": diag, "diag_start": diag_start}))
    rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--serve-echo"]:
        return run_echo()
    if argv[:1] == ["--serve-source"]:
        return run_source(argv[1], float(argv[2]), float(argv[3]), int(argv[4]) if len(argv) > 4 else 0)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measured time per setting (s)")
    parser.add_argument("--node", action="append", choices=("echo", "centroid"), help="node(s) under test")
    parser.add_argument("--centroid-args", action="append", metavar="ARGS", default=[],
                        help="also measure centroid_node with these arguments (repeatable; in the same run): "
                             "'-p NAME:=VALUE ...' after --ros-args, NAME=VALUE words in its environment, "
                             "e.g. '-p full_search_every:=1' or 'OPENCV_FOR_THREADS_NUM=1'")
    parser.add_argument("--streams", nargs="+", metavar="SIZE@FPS",
                        help=f"streams to measure (default {' '.join(SHORT_STREAMS)}; sizes {', '.join(SIZES)})")
    parser.add_argument("--profiles", nargs="+", choices=("default", "shm"), default=None,
                        help="Fast DDS profiles (default: shm; with --all both)")
    parser.add_argument("--all", action="store_true", help="every size x 15/30/60/200 fps x both profiles")
    parser.add_argument("--overload", action="store_true",
                        help="centroid_node at 1080p at twice its capacity (latency, memory, drops)")
    parser.add_argument("--json", metavar="FILE", help="write every measurement to FILE")
    args = parser.parse_args(argv)
    nodes = (args.node or ["echo", "centroid"]) + [f"centroid[{a.strip()}]" for a in args.centroid_args]
    os.environ.setdefault("AMENT_PREFIX_PATH", str(REPO / ".venv"))
    if args.seconds <= 0:
        print("ERROR: --seconds must be > 0", file=sys.stderr)
        return 2
    if args.overload:
        return overload(args.seconds)
    streams = [f"{s}@{r:g}" for s in SIZES for r in RATES] if args.all else (args.streams or list(SHORT_STREAMS))
    parsed = []
    for st in streams:
        size, _, rate = st.partition("@")
        try:
            fps = float(rate)
        except ValueError:
            fps = -1.0
        if size not in SIZES or not 0 < fps <= 2000:
            print(f"ERROR: stream {st!r} is not SIZE@FPS with SIZE one of {', '.join(SIZES)} and 0 < FPS <= 2000",
                  file=sys.stderr)
            return 2
        parsed.append((size, fps))
    profiles = args.profiles or (["default", "shm"] if args.all else ["shm"])
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {args.seconds:g} s per setting", flush=True)
    print(f"{'node':9s} {'profile':8s} {'size':6s} {'fps':>5s} {'sent':>6s} {'recv':>6s} {'answd':>6s} {'out/s':>7s} "
          f"{'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} {'cpu ms/fr':>9s}")
    label = {kind: kind if len(kind) <= 9 else f"centroid{i}" for i, kind in enumerate(nodes)}
    for kind in nodes:
        if label[kind] != kind:
            print(f"  {label[kind]} = centroid_node with {kind[len('centroid['):-1]}", flush=True)
    rows = []
    for size, rate in parsed:
        for prof in profiles:
            res = {}
            for kind in nodes:
                r = measure(kind, size, rate, args.seconds, prof == "shm")
                res[kind] = r
                rows.append({"node": kind, "profile": prof, "size": size, "fps": rate, **r})
                frac = r["received"] / max(r["sent"], 1)
                print(f"{label[kind]:9s} {prof:8s} {size:6s} {rate:5.0f} {r['sent']:6d} {r['received']:6d} {frac:6.1%} "
                      f"{r['rate']:7.1f} {r['p50']:8.2f} {r['p99']:8.2f} {r['max']:8.2f} {r['cpu_ms']:9.2f}",
                      flush=True)
                if "stages" in r:
                    print(stages_text(r["stages"], r.get("threads_cpu_ms", {}), r["minor_faults_per_frame"]),
                          flush=True)
            for kind in (k for k in res if k.startswith("centroid") and "echo" in res):
                print(f"  {size}@{rate:g} {prof}: {label[kind]} p99 / echo p99 = "
                      f"{res[kind]['p99'] / res['echo']['p99']:.2f}x", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


def overload(seconds: float) -> int:
    """centroid_node at 1080p: capacity C, then 2 C for ``seconds``."""
    cap = measure("centroid", "1080p", 200.0, 4.0, True)
    capacity = cap["rate"]
    print(f"centroid_node capacity at 1080p (images offered at 200/s): {capacity:.1f} answers/s, "
          f"p50 {cap['p50']:.1f} ms; echo at the same offer:", flush=True)
    echo = measure("echo", "1080p", 200.0, 4.0, True)
    print(f"  echo {echo['rate']:.1f} answers/s, p50 {echo['p50']:.1f} ms", flush=True)
    rate = 2.0 * capacity
    res = measure("centroid", "1080p", rate, seconds, True, raw=True)
    lat, arr = np.array(res["lat"]), np.array(res["arrival"])
    thirds = [lat[(arr >= seconds * k / 3) & (arr < seconds * (k + 1) / 3)] for k in range(3)]
    d0, d1 = res["diag_start"], res["diag"]

    def delta(key):
        return int(d1.get(key, 0)) - int(d0.get(key, 0))

    answered = len(lat)
    print(f"overload: offered {res['sent']} images at {rate:.1f}/s (2 x capacity) for {seconds:.0f} s; "
          f"answered {answered} ({answered / seconds:.1f}/s)")
    for k, t in enumerate(thirds):
        if len(t):
            print(f"  latency third {k + 1}: p50 {np.percentile(t, 50):7.1f} ms  p99 {np.percentile(t, 99):7.1f} ms  "
                  f"max {t.max():7.1f} ms  ({len(t)} answers)")
    rss = [r for r in res["rss_kb"] if r > 0]
    if rss:
        q = max(1, len(rss) // 4)
        print(f"  node RSS: first quarter mean {np.mean(rss[:q]) / 1024:.1f} MiB, last quarter mean "
              f"{np.mean(rss[-q:]) / 1024:.1f} MiB (max {max(rss) / 1024:.1f} MiB, {len(rss)} samples)")
    print(f"  /diagnostics during the run: received {delta('frames_received')}, processed "
          f"{delta('frames_processed')}, dropped {delta('frames_dropped')} (in the node "
          f"{delta('frames_dropped_node')}, missing from stamps {delta('frames_missing_stamps')}); "
          f"not answered by the sink's count: {res['sent'] - answered}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
