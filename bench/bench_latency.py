"""Latency and throughput of image topics between processes: the limit a node can reach.

A source (this process) publishes mono8 images on ``camera/image_raw`` at a set rate with
the publish time as header stamp; a node in another process answers each image on
``centroids`` (a PointCloud2 with the image's header); this process stamps the answer's
arrival. Latency = arrival - image stamp (one clock: same machine). The node under test
is a bare rclpy echo node (``--node echo``: the transport limit) and, when it exists,
``centroid_node`` (``--node centroid``), measured in the same run.

Prints, per resolution x rate x Fast DDS profile: frames sent, answers received,
throughput (answers/s), p50 and p99 latency (ms). No pass/fail: numbers to compare
with each other (e.g. centroid_node p50 / echo p50 at the same setting).

    .venv/bin/python bench/bench_latency.py [--seconds 3] [--node echo --node centroid]
"""
from __future__ import annotations

import argparse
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
RATES = (15, 30, 60)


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


def node_command(kind: str) -> list[str]:
    if kind == "echo":
        return [sys.executable, str(Path(__file__).resolve()), "--serve-echo"]
    if kind == "centroid":
        return [sys.executable, "-m", "vps_centroid.ros.centroid_node"]
    raise SystemExit(f"ERROR: unknown node {kind!r} (echo or centroid)")


def measure(kind: str, size: str, rate_hz: float, seconds: float, shm: bool) -> dict:
    domain = random.SystemRandom().randint(60, 99)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if shm:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    # the source/sink process must use the same profile: run it as a child too
    proc = subprocess.Popen(node_command(kind), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sink = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--serve-source", size, str(rate_hz), str(seconds)],
        env=env, capture_output=True, text=True, timeout=seconds + 60)
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    if sink.returncode != 0:
        raise SystemExit(f"ERROR: source failed: {sink.stderr.strip().splitlines()[-1:]}")
    sent, *lat = sink.stdout.split()
    lat_ms = np.array([float(v) for v in lat])
    return {"sent": int(sent), "received": len(lat_ms), "rate": len(lat_ms) / seconds,
            "p50": float(np.percentile(lat_ms, 50)) if len(lat_ms) else float("nan"),
            "p99": float(np.percentile(lat_ms, 99)) if len(lat_ms) else float("nan")}


def run_source(size: str, rate_hz: float, seconds: float) -> int:
    """Publish images at rate_hz for seconds (after the node matched); print sent count and
    the latencies (ms) of the answers."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, PointCloud2

    rclpy.init()
    node = rclpy.create_node("bench_source")
    pub = node.create_publisher(Image, "camera/image_raw", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    lat: list[float] = []

    def on_answer(msg):
        st = msg.header.stamp
        lat.append((time.time_ns() - (st.sec * 1_000_000_000 + st.nanosec)) / 1e6)

    sub = node.create_subscription(PointCloud2, "centroids", on_answer,
                                   QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    end = time.monotonic() + 30
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    h, w = SIZES[size]
    rng = np.random.default_rng(0)
    payload = rng.integers(0, 256, h * w, dtype=np.uint8).tobytes()
    msg = Image(height=h, width=w, encoding="mono8", step=w)
    msg.data = payload
    # warm-up: one second, not counted
    period = 1.0 / rate_hz
    sent = 0
    for phase, duration in (("warm", 1.0), ("run", seconds)):
        if phase == "run":
            lat.clear()
            sent = 0
        t_next = time.monotonic()
        t_end = t_next + duration
        while time.monotonic() < t_end:
            now_ns = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
            pub.publish(msg)
            sent += 1
            t_next += period
            while time.monotonic() < t_next:
                ex.spin_once(timeout_sec=max(0.0, t_next - time.monotonic()))
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    print(sent, *[f"{v:.3f}" for v in lat])
    rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--serve-echo"]:
        return run_echo()
    if argv[:1] == ["--serve-source"]:
        return run_source(argv[1], float(argv[2]), float(argv[3]))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measured time per setting (s)")
    parser.add_argument("--node", action="append", choices=("echo", "centroid"), help="node(s) under test")
    parser.add_argument("--sizes", nargs="+", default=list(SIZES), choices=list(SIZES))
    parser.add_argument("--rates", nargs="+", type=float, default=list(RATES))
    args = parser.parse_args(argv)
    nodes = args.node or ["echo"]
    os.environ.setdefault("AMENT_PREFIX_PATH", str(REPO / ".venv"))
    print(f"{'node':9s} {'profile':8s} {'size':6s} {'fps':>5s} {'sent':>6s} {'recv':>6s} {'out/s':>7s} "
          f"{'p50 ms':>8s} {'p99 ms':>8s}")
    for size in args.sizes:
        for rate in args.rates:
            for shm in (False, True):
                for kind in nodes:
                    r = measure(kind, size, rate, args.seconds, shm)
                    print(f"{kind:9s} {'shm' if shm else 'default':8s} {size:6s} {rate:5.0f} {r['sent']:6d} "
                          f"{r['received']:6d} {r['rate']:7.1f} {r['p50']:8.2f} {r['p99']:8.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
