"""The live pipeline of ``make demo``: synthetic_camera (camera_sync) -> centroid_node ->
recorder, as separate processes for about 30 s, then the analysis of the recording.

    python -m vps_analysis.live_demo --out DIR [--seconds 30] [--preset camera_sync]

Each stage is its own process, as on a robot (``python -m vps_centroid.ros.NAME``, the
same code as ``ros2 run vps_centroid NAME``), over DDS with LOCALHOST discovery, a domain
id of its own and the Fast DDS profile ``config/fastdds_shm.xml`` (shared memory sized for
1080p, UDP on 127.0.0.1 only) through ``FASTRTPS_DEFAULT_PROFILES_FILE``. centroid_node uses the binary
estimator (the paper's method, ``--estimator`` to change it), so the report compares like
with like. The recording is ``DIR/live.mcap``. When the run is over every process gets SIGINT and is waited for (the
recorder finishes the file); a stage that exited early or with an error makes the demo exit
non-zero. Then ``vps_analysis report`` writes ``DIR/live_report/`` (or, without the report
command, a centroid summary: std per axis averaged over the features, printed and in
``DIR/live_summary.json``).

This module starts processes but imports no rclpy itself (the layering of vps_analysis).
"""
from __future__ import annotations

import argparse
import importlib.util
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

__all__ = ["main", "run_pipeline", "centroid_summary"]


#: ROS 2 domain ids usable on one machine with the default port mapping (0-101 on Linux;
#: 102-232 collide with the ephemeral port range)
DOMAIN_RANGE = (0, 101)
#: where a random domain is drawn when ROS_DOMAIN_ID is not set (away from the low ids
#: other people's ROS 2 setups use)
RANDOM_DOMAINS = (60, 99)


def resolve_domain(domain_id: int | None = None, environ=None) -> tuple[int, str]:
    """(ROS_DOMAIN_ID to run on, where it came from): ``domain_id`` if given, else the
    user's ``ROS_DOMAIN_ID`` if set, else a random one in 60-99. A bad value is a
    ValueError naming it."""
    environ = os.environ if environ is None else environ
    if domain_id is not None:
        value, origin = domain_id, "as asked"
    elif environ.get("ROS_DOMAIN_ID", "").strip():
        text = environ["ROS_DOMAIN_ID"].strip()
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID must be a whole number in {DOMAIN_RANGE[0]}-{DOMAIN_RANGE[1]}, "
                             f"got {text!r}") from None
        origin = "your ROS_DOMAIN_ID"
    else:
        return random.SystemRandom().randint(*RANDOM_DOMAINS), \
            f"random in {RANDOM_DOMAINS[0]}-{RANDOM_DOMAINS[1]}: ROS_DOMAIN_ID is not set"
    if not DOMAIN_RANGE[0] <= value <= DOMAIN_RANGE[1]:
        raise ValueError(f"{origin} must be in {DOMAIN_RANGE[0]}-{DOMAIN_RANGE[1]}, got {value}")
    return int(value), origin


def _env(domain_id: int, profile: Path | None) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.setdefault("AMENT_PREFIX_PATH", str(Path(sys.prefix)))
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def stop_processes(named, failed: list) -> None:
    """SIGINT each ``(name, Popen)`` in order (wait up to 20 s, then kill) and add a line to
    ``failed`` for each that had to be killed or exited non-zero."""
    for name, p in named:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                failed.append(f"{name} did not stop on SIGINT (killed)")
        if p.returncode not in (0, None) and not any(f.startswith(name) for f in failed):
            failed.append(f"{name} exited {p.returncode}")


def run_pipeline(out: Path, *, seconds: float = 30.0, preset: str = "camera_sync", block_size: int = 25,
                 estimator: str = "binary",
                 domain_id: int | None = None, profile: Path | None = PROFILE, startup_timeout_s: float = 60.0,
                 log=print) -> dict:
    """Run camera -> node -> recorder for ``seconds`` (counted from when the recorder has
    subscribed to the camera and the node); returns {"recording", "failed", "logs"}.

    ``failed`` lists the stages that ended before the SIGINT or exited non-zero."""
    out.mkdir(parents=True, exist_ok=True)
    rec = out / "live.mcap"
    if rec.exists():
        rec.unlink()
    domain_id, origin = resolve_domain(domain_id)
    env = _env(domain_id, profile)
    py = [sys.executable, "-m"]
    stages = [  # started in this order: the recorder first so it sees the first frames
        ("recorder", py + ["vps_centroid.ros.recorder", "--ros-args", "-p", f"output:={rec}"]),
        ("centroid_node", py + ["vps_centroid.ros.centroid_node", "--ros-args", "-p", f"block_size:={block_size}",
                                "-p", f"estimator:={estimator}"]),
        ("synthetic_camera", py + ["vps_centroid.ros.synthetic_camera", "--ros-args", "-p", f"preset:={preset}"]),
    ]
    logs = {name: (out / f"{name}.log").open("w") for name, _ in stages}
    procs = {}
    failed = []
    try:
        for name, cmd in stages:
            procs[name] = subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT)
            time.sleep(0.5)
        # the clock starts when the recorder has subscribed to the camera's and the node's topics
        ready = ("recording /camera/image_raw", "recording /centroids ")
        give_up = time.monotonic() + startup_timeout_s
        while not all(r in (out / "recorder.log").read_text() for r in ready):
            early = [n for n, p in procs.items() if p.poll() is not None]
            if early or time.monotonic() > give_up:
                failed.extend(f"{n} ended early (exit {procs[n].returncode})" for n in early)
                if not early:
                    failed.append(f"the pipeline did not come up within {startup_timeout_s:.0f} s")
                return {"recording": rec, "failed": failed, "logs": {n: out / f"{n}.log" for n in logs},
                        "domain_id": domain_id}
            time.sleep(0.2)
        log(f"  running {', '.join(procs)} (ROS_DOMAIN_ID {domain_id}, {origin}; profile "
            f"{profile.name if profile else 'default'}) "
            f"for {seconds:.0f} s ...", flush=True)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            early = [n for n, p in procs.items() if p.poll() is not None]
            if early:
                failed.extend(f"{n} ended early (exit {procs[n].returncode})" for n in early)
                break
            time.sleep(0.2)
    finally:
        # camera first, recorder last: it records the tail
        stop_processes([(n, procs[n]) for n in reversed(list(procs))], failed)
        for f in logs.values():
            f.close()
    return {"recording": rec, "failed": failed, "logs": {n: out / f"{n}.log" for n in logs}, "domain_id": domain_id}


def centroid_summary(path: Path, topic: str = "centroids") -> dict:
    """Std per axis of each feature over the recording's centroid clouds, averaged over the
    features (the paper's section 3.2.2 statistic), with the frame count."""
    from vps_analysis.bag import open_bag

    bag = open_bag(path)
    series: dict[int, list] = {}
    frames = 0
    for cloud in bag.centroids(topic):
        frames += 1
        for i, xy in zip(np.asarray(cloud.ids), np.asarray(cloud.xy)):
            series.setdefault(int(i), []).append(xy)
    stds = np.array([np.std(np.array(v), axis=0, ddof=1) for v in series.values() if len(v) > 2]).reshape(-1, 2)
    means = np.array([np.mean(np.array(v), axis=0) for v in series.values()]).reshape(-1, 2)
    return {"frames": frames, "features": len(series),
            "std_x_px": float(stds[:, 0].mean()) if len(stds) else float("nan"),
            "std_y_px": float(stds[:, 1].mean()) if len(stds) else float("nan"),
            "mean_xy_px": means.tolist()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--preset", default="camera_sync")
    p.add_argument("--block-size", type=int, default=25)
    p.add_argument("--estimator", default="binary",
                   help="centroid_node's estimator (default binary: the paper's method, so the report's "
                        "comparison with section 3.2.2 is like for like)")
    p.add_argument("--no-profile", action="store_true", help="Fast DDS defaults instead of config/fastdds_shm.xml")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID to run on (default: yours if set, else random "
                                                  f"in {RANDOM_DOMAINS[0]}-{RANDOM_DOMAINS[1]})")
    args = p.parse_args(argv)
    try:
        domain, origin = resolve_domain(args.domain_id)
    except ValueError as exc:
        print(f"ERROR: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    print(f"\n== Live pipeline: synthetic_camera ({args.preset}) -> centroid_node -> recorder, "
          f"{args.seconds:.0f} s, separate processes, on ROS_DOMAIN_ID {domain} ({origin})", flush=True)
    res = run_pipeline(args.out, seconds=args.seconds, preset=args.preset, block_size=args.block_size,
                       estimator=args.estimator, domain_id=domain,
                       profile=None if args.no_profile else PROFILE)
    rec = res["recording"]
    if res["failed"]:
        for f in res["failed"]:
            print(f"ERROR: {f} (log: {args.out})", file=sys.stderr)
        return 1
    if not rec.exists():
        print(f"ERROR: the recorder wrote no file {rec}", file=sys.stderr)
        return 1
    tail = [ln for ln in res["logs"]["recorder"].read_text().splitlines() if "wrote" in ln]
    print(f"  {tail[-1].split('] ', 1)[-1] if tail else 'recorded'}")
    print(f"-> {rec}  ({rec.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.1f} s)")
    if importlib.util.find_spec("vps_analysis.commands.report") is not None:
        report = args.out / "live_report"
        print(f"\n== Report of the live recording (vps_analysis report {rec.name})", flush=True)
        proc = subprocess.run([sys.executable, "-m", "vps_analysis", "report", str(rec), "--out", str(report)],
                              text=True)
        if proc.returncode != 0:
            print(f"ERROR: vps_analysis report exited {proc.returncode}", file=sys.stderr)
            return 1
        return 0
    s = centroid_summary(rec)
    (args.out / "live_summary.json").write_text(json.dumps(s, indent=1))
    print(f"  {s['frames']} centroid frames, {s['features']} features: std x {s['std_x_px']:.4f} px, "
          f"std y {s['std_y_px']:.4f} px (mean over features)")
    if s["frames"] < 2:
        print("ERROR: fewer than 2 centroid frames were recorded", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
