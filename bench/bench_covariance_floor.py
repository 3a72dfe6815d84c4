"""The eq. (3) floor of pose_averaged's covariance against the scatter it stands for.

Noiseless default camera (640 x 480, the packaged 6 x 6 front-on at 0.5 m, r = 15 px, the
``ideal`` image formation: area sampling and 8-bit levels 30/220): the averaged pose of a
still target keeps its quantization error however many frames are averaged. Over
placements of the target (``--phases`` sub-pixel phases x ``--seeds`` seeds, each a random
offset of +-3 px), the RMS of (block mean - truth) per component is compared with the
reported covariance's std, and the mean Mahalanobis distance^2 / 6 with 1.

    .venv/bin/python bench/bench_covariance_floor.py [--estimator binary] [--phases 10] [--seeds 20]
        [--map-step 0.01]

``--map-step``: build the floor's error maps on an unshifted ``step`` px grid, for this run
only (the package uses a 0.05 px grid shifted by half a step, ``quantization.FLOOR_GRID``).
The unshifted 0.05 px grid holds the symmetric placements (offset 0 or 1/2 px, where the
error of one axis vanishes by symmetry) at 10 % of its points: for ``weighted`` at r = 15 px,
190 levels, it gives sigma_q 0.000339 px where a 0.01 px grid gives 0.000374, which is why the
floor was 1.21x short for weighted before the shift. Measured: see the README.
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np

from vps_centroid.extract import extract
from vps_centroid.geometry import Pose
from vps_centroid.pose import PoseTracker
from vps_centroid.sim.scene import camera_for_radius, render_target
from vps_centroid.target import load_target

NAMES = ("x", "y", "z", "rot_x", "rot_y", "rot_z")


def floor_check(estimator: str = "binary", phases: int = 10, seeds: int = 20, block: int = 3) -> dict:
    target = load_target()
    cam = camera_for_radius(15, target)
    z = 0.5
    errs, covs = [], []
    for phase in np.linspace(0.0, 1.0, phases, endpoint=False):
        for seed in range(seeds):
            off_px = phase + np.random.default_rng(seed).uniform(-3, 3, 2)
            pose = Pose.facing(z, offset_m=tuple(off_px * z / cam.fx))
            feats = extract(render_target(cam, target, pose).image, estimator=estimator)
            tracker = PoseTracker(target, cam, block_size=block)
            for _ in range(block):               # identical frames: the scatter is 0, the floor stays
                step = tracker.process(feats)
            avg = step.averaged
            d = np.empty(6)
            d[:3] = avg.position_m - pose.translation_m
            d[3:] = cv2.Rodrigues(avg.pose.rotation @ pose.rotation.T)[0].ravel()
            errs.append(d)
            covs.append(avg.covariance)
    e, c = np.array(errs), np.array(covs)
    ratio = np.sqrt(np.mean(e ** 2, axis=0)) / np.sqrt(np.mean(np.diagonal(c, axis1=1, axis2=2), axis=0))
    maha = float(np.mean([v @ np.linalg.solve(m, v) for v, m in zip(e, c)]) / 6)
    return {"estimator": estimator, "n": len(e), "ratio": dict(zip(NAMES, ratio.tolist())),
            "mahalanobis_sqrt": float(np.sqrt(maha)), "min_diag": float(np.min(np.diagonal(c, axis1=1, axis2=2)))}


def use_map_step(step: float) -> None:
    """Build the quantization floor's error maps on a ``step`` px grid (this process only)."""
    import math

    from vps_centroid import quantization as q

    def maps(estimator, radius_q, contrast_q):
        err = q.quantization_errors(radius_q, (estimator,), step=step, render="exact",
                                    contrast_levels=contrast_q)[estimator]
        n = int(round(math.sqrt(len(err))))
        m = err.reshape(n, n, 2)[:-1, :-1]
        m = np.nan_to_num(m - np.nanmean(m, axis=(0, 1)))
        return np.moveaxis(m, 2, 0)
    q._error_maps = maps
    q._autocorrelation.cache_clear()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--estimator", action="append", choices=("binary", "weighted", "ellipse"))
    p.add_argument("--phases", type=int, default=10)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--map-step", type=float, default=None, help="error-map step (px) for this run (package: 0.05)")
    args = p.parse_args(argv)
    if args.map_step:
        use_map_step(args.map_step)
    for est in args.estimator or ["binary", "weighted", "ellipse"]:
        r = floor_check(est, args.phases, args.seeds)
        print(f"{est:8s} n={r['n']}: empirical rms / reported std " +
              " ".join(f"{k} {v:.3f}" for k, v in r["ratio"].items()) +
              f"; sqrt(mean Mahalanobis^2 / 6) {r['mahalanobis_sqrt']:.3f}; smallest variance {r['min_diag']:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
