"""The disc renderer against analytic truth."""
import math

import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.sim.render import disc_coverage_stack, render_discs


@pytest.mark.parametrize("radius", [0.7, 3.0, 15.0, 41.3])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.37, -0.21), (-0.5, 0.5)])
def test_exact_coverage_sums_to_disc_area(radius, offset):
    size = 2 * math.ceil(radius) + 5
    c = np.array([[size / 2 + offset[0], size / 2 + offset[1]]])
    cov = disc_coverage_stack(c, radius, (size, size))
    # pairwise sum of <= 1e4 coverages in [0, 1] (log2(1e4) eps ~ 3e-15 relative) of arcsin-based quadrant
    # areas, a few ulp each whichever SIMD kernel computes them: 1e-12
    assert cov.sum() == pytest.approx(math.pi * radius ** 2, rel=1e-12)
    assert cov.min() >= 0 and cov.max() <= 1


def test_exact_coverage_of_one_pixel_matches_dense_sampling():
    # a pixel cut by the circle edge: compare with a 2000 x 2000 point-sampled estimate
    c = np.array([[10.3, 9.8]])
    cov = disc_coverage_stack(c, 6.0, (21, 21))[0]
    i, j = 10, 16                                   # x in [15.5, 16.5]: the edge passes at 16.3
    s = (np.arange(2000) + 0.5) / 2000 - 0.5
    xx, yy = np.meshgrid(j + s, i + s)
    dense = np.mean((xx - 10.3) ** 2 + (yy - 9.8) ** 2 <= 36.0)
    assert 0.05 < cov[i, j] < 0.95
    assert cov[i, j] == pytest.approx(dense, abs=1e-3)


def test_pathre16_counts_sub_pixel_centres_capped_at_255():
    c = np.array([[12.21, 11.87]])
    out = disc_coverage_stack(c, 8.5, (25, 25), mode="pathre16")[0] * 255
    exact = disc_coverage_stack(c, 8.5, (25, 25), mode="exact")[0]
    sub = (np.arange(16) + 0.5) / 16 - 0.5
    for (i, j) in [(11, 20), (4, 12), (6, 7), (12, 12)]:
        xx, yy = np.meshgrid(j + sub, i + sub)
        count = int(((xx - 12.21) ** 2 + (yy - 11.87) ** 2 <= 8.5 ** 2).sum())
        expect = 255 if exact[i, j] >= 1 else min(count, 255)
        assert out[i, j] == expect
    assert np.all(out == np.rint(out))


def test_render_discs_levels_and_dark_polarity():
    img = render_discs((40, 40), [(20, 20)], 8, foreground=30, background=200)
    assert img.dtype == np.uint8
    assert img[20, 20] == 30 and img[0, 0] == 200
    img16 = render_discs((40, 40), [(20, 20)], 8, foreground=60000, background=1000, dtype=np.uint16)
    assert img16.dtype == np.uint16 and img16[20, 20] == 60000


def test_bad_radius_is_refused():
    with pytest.raises(ParameterError, match="radius"):
        disc_coverage_stack(np.zeros((1, 2)), 0.0, (5, 5))
    with pytest.raises(ParameterError, match="render mode"):
        disc_coverage_stack(np.zeros((1, 2)), 1.0, (5, 5), mode="fancy")
