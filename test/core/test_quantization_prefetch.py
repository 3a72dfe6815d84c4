"""The quantization tables computed off the hot path are the ones computed on it."""
import time

import numpy as np

from vps_centroid import quantization as q


def test_prefetched_neighbour_keys_are_cached_and_equal():
    xy = np.array([[10.3, 20.1], [55.7, 20.4], [10.1, 64.9]])
    q.prefetch("binary", 9.1, 131.2)              # key (binary, 9.0, 131): neighbours 130, 132, r 8.75, 9.25
    end = time.monotonic() + 60
    want = {("binary", 9.0, 130), ("binary", 9.0, 132), ("binary", 9.25, 131), ("binary", 8.75, 131)}
    while not want <= q._done and time.monotonic() < end:
        time.sleep(0.05)
    assert want <= q._done
    got = q.quantization_covariance("binary", 9.0, xy, 130.0)          # from the cache
    fresh = q._autocorrelation.__wrapped__("binary", 9.0, 130)           # computed again, here
    n = fresh.shape[-1]
    d = xy[None] - xy[:, None]
    ix, iy = np.rint(d[..., 0] * n).astype(int) % n, np.rint(d[..., 1] * n).astype(int) % n
    assert np.array_equal(got.reshape(3, 2, 3, 2)[:, 0, :, 0], fresh[0, 0][iy, ix])
