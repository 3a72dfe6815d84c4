"""``make demo`` / ``python -m vps_analysis.demo --out DIR``: the package at work.

Steps (each prints what it did and where the files are):
1. the quantization study of section 3.1 (Fig. 2) with our three estimators, beside the
   paper's R = 20 px value;
2. extraction on a rendered 6 x 6 target with gray noise, checked against the renderer's
   truth;
3. extraction on the real BoofCV photos (10 x 8 dark circles), with overlay images;
4. the live pipeline: synthetic_camera (camera_sync) -> centroid_node -> recorder as
   separate processes over DDS for about 30 s, then ``vps_analysis report`` of the
   recording (:mod:`vps_analysis.live_demo`), on your ``ROS_DOMAIN_ID`` when it is set
   (else a random one in 60-99); the demo prints which;
5. the replay: ``bags/camera_sync.mcap`` played (player) through centroid_node into the
   recorder, separate processes (:mod:`vps_analysis.replay_demo`).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from vps_centroid.errors import VpsError

REPO = Path(__file__).resolve().parents[1]
PHOTOS = REPO / "data" / "boofcv" / "circle_regular_calib"
BOOFCV_TARGET = REPO / "config" / "target_boofcv_10x8.yaml"


def _step(title: str) -> float:
    print(f"\n== {title}", flush=True)
    return time.perf_counter()


def quantization_step(out: Path) -> None:
    from .cli import write_json
    from .commands.quantization import plot, summary_lines
    from .quantization import quantization_study
    t = _step("1. Spatial quantization (paper section 3.1, Fig. 2): 49 radii x 441 offsets x 3 estimators")
    result = quantization_study(np.arange(2, 51))
    plot(result, out / "fig2_quantization.png")
    write_json(str(out / "quantization.json"), result.to_json())
    print("\n".join(summary_lines(result)))
    print(f"-> {out / 'fig2_quantization.png'}  ({time.perf_counter() - t:.1f} s)")


def rendered_target_step(out: Path) -> None:
    from vps_centroid.extract import extract
    from vps_centroid.sim.render import render_discs

    from .commands.extract import draw_overlay
    t = _step("2. Extraction on a rendered 6 x 6 target (radius 15 px, gray noise 1 level)")
    rng = np.random.default_rng(7)
    r, c = np.divmod(np.arange(36), 6)
    truth = np.stack([100 + c * 85, 40 + r * 80], axis=1) + rng.uniform(-0.5, 0.5, (36, 2))
    clean = render_discs((480, 640), truth, 15.0, foreground=220, background=30, dtype=np.float64)
    img = np.clip(np.rint(clean + rng.normal(0, 1.0, clean.shape)), 0, 255).astype(np.uint8)
    for est in ("binary", "weighted", "ellipse"):
        f = extract(img, estimator=est)
        d = np.linalg.norm(f.xy[:, None] - truth[None], axis=2)
        err = f.xy - truth[d.argmin(axis=1)]
        print(f"  {est:<8}: {len(f)} found; error vs truth: rms {np.sqrt((err ** 2).mean()):.4f} px, "
              f"max {np.abs(err).max():.4f} px")
    draw_overlay(img, extract(img), out / "rendered_6x6_overlay.png")
    print(f"-> {out / 'rendered_6x6_overlay.png'}  ({time.perf_counter() - t:.1f} s)")


def photos_step(out: Path) -> None:
    import cv2

    from vps_centroid.extract import extract

    from .commands.extract import draw_overlay
    t = _step("3. Extraction on real photos (BoofCV, CC-BY-4.0: 10 x 8 dark circles, clip, shadows)")
    for path in sorted(PHOTOS.glob("image*.jpg")):
        img = cv2.imread(str(path))
        f = extract(img, polarity="dark")
        draw_overlay(img, f, out / f"{path.stem}_overlay.png")
        print(f"  {path.name}: {len(f)} circles (expected 80); rejected {f.rejected}")
    print(f"-> {out}/image0000*_overlay.png  ({time.perf_counter() - t:.1f} s)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vps_analysis.demo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
    p.add_argument("--seconds", type=float, default=30.0, help="length of the live run (default 30 s)")
    p.add_argument("--no-live", action="store_true", help="skip the live pipeline (needs rclpy)")
    p.add_argument("--domain-id", type=int,
                   help="ROS_DOMAIN_ID of the live pipeline (default: yours if set, else a random one in 60-99; "
                        "the demo says which it used)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        quantization_step(out)
        rendered_target_step(out)
        photos_step(out)
    except VpsError as exc:
        print(f"ERROR: {exc}", file=sys.stderr)
        return 2
    if not args.no_live:
        from . import live_demo
        rc = live_demo.main(["--out", str(out / "live"), "--seconds", str(args.seconds)]
                            + (["--domain-id", str(args.domain_id)] if args.domain_id is not None else []))
        if rc != 0:
            return rc
        from . import replay_demo
        rc = replay_demo.main([str(REPO / "bags" / "camera_sync.mcap"), "--out", str(out / "replay")])
        if rc != 0:
            return rc
    print(f"\nDone. Everything is in {out.resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
