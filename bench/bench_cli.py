"""Benchmark: start-up of the command line (issue 11: ``--help`` and a bad-path error in
<= 0.5 s).

Each command runs in a fresh subprocess (``python -m vps_analysis ...``), 5 times; the
median wall time is printed beside the peer measured in the same run: a bare
``python -c pass`` of the same interpreter (the floor no import can beat), and
``python -c "import numpy, cv2"`` (what the old start-up paid at least, before any
command module). Say the machine's load (``uptime``) with the numbers.

    .venv/bin/python bench/bench_cli.py [--repeats 5]
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

LIMIT_S = 0.5

CASES = [
    ("python -c pass (floor)", ["-c", "pass"]),
    ("python -c 'import numpy, cv2' (peer)", ["-c", "import numpy, cv2"]),
    ("vps_analysis --help", ["-m", "vps_analysis", "--help"]),
    ("vps_analysis pose /nope.mcap", ["-m", "vps_analysis", "pose", "/nope.mcap"]),
]


def time_once(args: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the child): on a loaded machine the CPU time is what an idle one's
    wall time would be (the start-up is single-threaded)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=dict(os.environ, MPLBACKEND="Agg"), check=False)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    load = os.getloadavg()[0]
    floor = None
    print(f"CLI start-up, median of {a.repeats} runs (load average {load:.1f} on {os.cpu_count()} cores)")
    worst = worst_cpu = 0.0
    for label, args in CASES:
        runs = [time_once(args) for _ in range(a.repeats)]
        med = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        floor = med if floor is None else floor
        tail = ""
        if args[0] == "-m":
            worst, worst_cpu = max(worst, med), max(worst_cpu, cpu)
            tail = f"  {'<=' if med <= LIMIT_S else '>'} {LIMIT_S} s"
        print(f"  {label:<40} wall {med:6.3f} s, CPU {cpu:6.3f} s  ({med / floor:4.1f} x the bare "
              f"interpreter's wall){tail}")
    print(f"worst vps_analysis case: wall {worst:.3f} s ({'met' if worst <= LIMIT_S else 'NOT met'}: <= {LIMIT_S} s), "
          f"CPU {worst_cpu:.3f} s ({'met' if worst_cpu <= LIMIT_S else 'NOT met'} on an idle machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
