"""Small simulated recordings for the batch tests, made with ``vps_analysis simulate``'s
library functions (160 x 120 mono8, circles of radius 6 px, 15 fps, no ground truth)."""
import argparse

from vps_analysis.batch import run_batch
from vps_analysis.commands import simulate

#: report options kept small for CI: the statistics of section 3.2.2, lags to 40, 20 noise images
REPORT_OPTS = "--max-lag 40 --block-size 8 --noise-frames 20"
#: 12 recordings: cam0..cam3 x 3 days, line jitter growing on cam3
N_CAM, N_DAY = 4, 3
BAD = "cam1_2026-03-02.mcap"


PATTERN = r"(?P<camera>cam\d+)_(?P<start>\d{4}-\d{2}-\d{2})"


def batch(inputs, out, scheduler, **kw):
    return run_batch(inputs, out, analyses=("report",), options={"report": REPORT_OPTS}, scheduler=scheduler,
                     id_pattern=PATTERN, report_pages=False, dashboard=False, progress=False,
                     log=lambda s: None, **kw)


def sim_args(**kw) -> argparse.Namespace:
    """The simulate command's arguments with its defaults, small images, and ``kw``."""
    p = argparse.ArgumentParser()
    simulate.add_arguments(p)
    ns = p.parse_args(["--frames", "1", "--out", "unused.mcap"])
    ns.width, ns.height, ns.radius = 160, 120, 6.0
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def make_recording(path, *, frames=150, seed=0, preset="camera_sync", effects=(), start_ns=None) -> str:
    """Write one recording; ``effects`` are ``--effect`` specs (``line_jitter:sigma_px=0.1``)."""
    from vps_centroid.sim.simulator import Simulator

    ns = sim_args(frames=frames, seed=seed, preset=preset)
    sim = Simulator(simulate.build_scene(ns), simulate.build_effects(preset, list(effects)), seed=seed)
    simulate.check_fits(sim)
    simulate.write_recording(sim, frames, path, truth=False)
    return str(path)


def corrupt(path) -> None:
    """Zero 64 KiB in the middle of the file (a lost disk block, inside a compressed chunk); the
    header, footer and summary stay intact, so only reading the data can find it."""
    with open(path, "r+b") as f:
        f.seek(0, 2)
        size = f.tell()
        f.seek(size // 2)
        f.write(bytes(65536))
