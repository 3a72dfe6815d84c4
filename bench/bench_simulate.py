"""Benchmark: simulated frames written to MCAP per second (640 x 480, 36 circles, line jitter).

Target (issue 3): >= 150 frames/s. Printed beside a peer measured in the same run: writing
the same number of *pre-rendered* frames to MCAP (the I/O floor), so the ratio says what
the simulator costs on top of the recording itself on this machine.

    .venv/bin/python bench/bench_simulate.py [--frames 600] [--compression zstd|lz4|none]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from vps_analysis.bag import BagWriter, camera_info_msg, image_msg
from vps_analysis.commands.simulate import write_recording
from vps_centroid.sim import LineJitter, Scene, Simulator


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    ap.add_argument("--sigma-px", type=float, default=0.05, help="line jitter per line (px)")
    a = ap.parse_args(argv)
    scene = Scene.stationary(radius_px=15.0)                      # 640 x 480, default 6 x 6 target
    sim = Simulator(scene, [LineJitter(sigma_px=a.sigma_px)], seed=0)
    assert int(sim.formation(0).visible.sum()) == 36
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        # warm-up (formation tables, imports)
        write_recording(sim, 10, out, truth=False, compression=a.compression)
        t0 = time.perf_counter()
        write_recording(sim, a.frames, out, truth=False, compression=a.compression)
        t_sim = time.perf_counter() - t0
        size = out.stat().st_size
        t0 = time.perf_counter()
        write_recording(sim, a.frames, out, truth=True, compression=a.compression)
        t_truth = time.perf_counter() - t0
        img = next(sim.run(1)).image
        peer = Path(tmp) / "peer.mcap"
        t0 = time.perf_counter()
        with BagWriter(peer, compression=None if a.compression == "none" else a.compression) as bag:
            bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
            bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
            for n in range(a.frames):
                t = 1_000_000_000 + n * 66_666_667
                bag.write("/camera/image_raw", t, image_msg(img, t))
                bag.write("/camera/camera_info", t, camera_info_msg(scene.camera, t))
        t_peer = time.perf_counter() - t0
    fps, fps_truth, fps_peer = a.frames / t_sim, a.frames / t_truth, a.frames / t_peer
    print(f"simulate -> MCAP ({a.compression}), 640x480, 36 circles, line jitter {a.sigma_px} px: "
          f"{fps:.0f} frames/s ({size / a.frames / 1e3:.0f} kB/frame); with ground truth {fps_truth:.0f} frames/s")
    print(f"peer: pre-rendered frames -> MCAP: {fps_peer:.0f} frames/s; simulator+writer / writer alone = "
          f"{fps / fps_peer:.2f}")
    print(f"target >= 150 frames/s: {'met' if fps >= 150 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
