"""Tiny recordings for the analysis tests: a 6 x 6 grid of discs moved by known shifts."""
import numpy as np

from vps_analysis.bag import BagWriter, image_msg, pointcloud2
from vps_centroid.sim.render import render_discs

T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 66_666_667
SHAPE = (240, 320)
CENTRES = np.array([[40.3 + 45 * c, 30.2 + 36 * r] for r in range(6) for c in range(6)], float)
RADIUS = 10.0


def image(shift, *, rng=None, noise=0.0):
    img = render_discs(SHAPE, CENTRES + np.asarray(shift), np.full(len(CENTRES), RADIUS),
                       foreground=220, background=30)
    if noise:
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return img


def write_discs(path, shifts, *, stamps_ns=None, images=True, centroids=False, noise=0.0, seed=0,
                chunk_size=1 << 20):
    """Write frames with the grid moved by ``shifts`` (T, 2) px; optional centroid topic
    with the exact shifted centres (ids row-major). Returns the stamps used."""
    shifts = np.asarray(shifts, float)
    rng = np.random.default_rng(seed)
    st = T0_NS + np.arange(len(shifts)) * PERIOD_NS if stamps_ns is None else np.asarray(stamps_ns)
    with BagWriter(path, chunk_size=chunk_size) as bag:
        if images:
            bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        if centroids:
            bag.add_topic("/centroids", "sensor_msgs/msg/PointCloud2")
        for i, s in enumerate(shifts):
            t = int(st[i])
            log = T0_NS + i * PERIOD_NS  # log time in write order; header stamp ``t``
            if images:
                bag.write("/camera/image_raw", log, image_msg(image(s, rng=rng, noise=noise), t))
            if centroids:
                xy = CENTRES + s
                bag.write("/centroids", log, pointcloud2(np.arange(36), xy, np.full(36, np.pi * RADIUS ** 2),
                                                       stamp_ns=t))
    return st
