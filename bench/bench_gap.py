"""Benchmark: gap diagnosis of a 1,500-frame VGA recording (target: <= 3 min on this machine,
issue 18; it was <= 10 min in issue 7). The machine's load (1-min average, before and after)
is printed with the times: on a shared machine the time depends on it.

    .venv/bin/python bench/bench_gap.py [--frames 1500] [--replicas 6] [--signal] [--blas-threads N]

The recording is the size of the gap matrix's median recording (``test/gap/matrix.py``:
VGA, 1,500 frames, the 6 x 6 target at 15 px; most of its recordings are 300-1,500 frames).
``--blas-threads N`` pins OpenBLAS to N threads (set before numpy loads; a threaded BLAS
spin-waits on a loaded machine) for the measurement pass; the diagnosis itself runs with one
BLAS thread whatever it is (``diagnose``: as the batch's workers).

The CPU time of the process is printed too: on this shared machine the wall time is mostly
the others' load (the process gets a fraction of a core), while the CPU time is what the
diagnosis costs; the diagnosis is single-threaded, so on an idle core its wall time is about
its CPU time.

``--signal`` records the wobble with the signal-stage effects instead of the jitter (a
2.5 MHz cable, 15 mV of coherent pulses), so their fits (renders through the simulator) are
timed too.

Prints the wall time of the whole diagnosis (measure + baseline replicas + fits) and, as a
peer measured in the same run, the time of one measurement pass over the recording
(extraction + identification + pixel statistics), with the ratio.
"""
from __future__ import annotations

import argparse
import os
import sys

if "--blas-threads" in sys.argv:                 # before numpy loads: OpenBLAS reads it once
    os.environ["OPENBLAS_NUM_THREADS"] = sys.argv[sys.argv.index("--blas-threads") + 1]
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test" / "gap"))

from generator import Spec, generate  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_analysis.gap.baseline import make_baseline  # noqa: E402
from vps_analysis.gap.diagnose import diagnose  # noqa: E402
from vps_analysis.gap.measure import measure  # noqa: E402
from vps_centroid.target import load_target  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=1500)
    ap.add_argument("--replicas", type=int, default=6)
    ap.add_argument("--signal", action="store_true", help="add lowpass and coherent_noise to the recording")
    ap.add_argument("--blas-threads", type=int, help="OpenBLAS threads (default: the library's, one per core)")
    a = ap.parse_args(argv)
    effects = {"sync_wobble": {"amplitude_x_px": 0.012, "amplitude_y_px": 0.006, "period_s": 6.0},
               "line_jitter": {"sigma_px": 0.04}}
    if a.signal:
        # three effects (the diagnosis names at most three): the wobble and both signal-stage ones
        effects = {"sync_wobble": effects["sync_wobble"], "lowpass": {"cutoff_hz": 2.5e6, "order": 2},
                   "coherent_noise": {"amplitude_mv": 15.0, "frequency_hz": 26113.0, "duty": 0.1}}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.mcap"
        generate(Spec(effects=effects, frames=a.frames, seed=5), path)
        tgt = load_target()
        bag = open_bag(path)
        cam = bag.camera_info()

        def frames():
            first = None
            for fr in bag.images():
                first = fr.stamp_ns if first is None else first
                yield (fr.stamp_ns - first) * 1e-9, fr.image
        load0 = os.getloadavg()[0]
        c0 = time.process_time()
        t0 = time.perf_counter()
        rec = measure(frames(), tgt)
        t_measure = time.perf_counter() - t0
        bl = make_baseline(rec, cam, tgt)
        d_ = diagnose(rec, bl, cam, tgt, replicas=a.replicas)
        total = time.perf_counter() - t0
        cpu = time.process_time() - c0
    load1 = os.getloadavg()[0]
    print(f"the matrix's median recording: frames {a.frames} (640x480, 36 circles r=15), replicas {a.replicas}, "
          f"effects {sorted(effects)}, OpenBLAS threads {os.environ.get('OPENBLAS_NUM_THREADS', 'default')}")
    print(f"load average (1 min) {load0:.1f} before, {load1:.1f} after, on {os.cpu_count()} cores")
    print(f"one measurement pass: {t_measure:.1f} s ({a.frames / t_measure:.0f} frames/s)")
    print(f"whole gap diagnosis (measure + baseline + replicas + fits): {total:.1f} s = {total / 60:.2f} min "
          f"(target <= 3 min) = {total / t_measure:.1f}x one measurement pass")
    print(f"CPU time of this process: {cpu:.1f} s = {cpu / 60:.2f} min ({cpu / total:.0%} of the wall time: the "
          f"rest went to the machine's other load; single-threaded, so about the wall time on an idle core)")
    print(f"verdict: {d_.verdict_text}; gap {d_.gap:.3g} -> {d_.gap_after:.3g}, floor {d_.floor:.3g}")
    return 0 if total <= 180 else 1


if __name__ == "__main__":
    raise SystemExit(main())
