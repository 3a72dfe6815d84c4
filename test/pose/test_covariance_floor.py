"""pose_averaged on a noiseless camera: never exactly 0, and equal to the eq. (3) floor
(the estimator's quantization error with its correlations over the grid, through the pose
Jacobian) checked against the scatter of block means over seeds and sub-pixel phases."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.pose import PoseOptions
from vps_centroid.quantization import quantization_covariance, sigma_q_px

_spec = importlib.util.spec_from_file_location(
    "bench_covariance_floor", Path(__file__).resolve().parents[2] / "bench" / "bench_covariance_floor.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_binary_floor_matches_the_scatter_of_block_means():
    # 4 phases x 20 seeds = 80 placements: the mean of a chi^2_6 / 6 over 80 has a relative
    # std of sqrt(2 / 480) = 6.5 %, so its square root 3.2 %: 10 % is three of those
    r = bench.floor_check("binary", phases=4, seeds=20)
    assert r["min_diag"] > 0
    assert abs(r["mahalanobis_sqrt"] - 1) < 0.10, r
    for name in ("x", "y", "z", "rot_x", "rot_y"):
        assert abs(r["ratio"][name] - 1) < 0.15, r          # per component: std of std 8 % at n = 80


def test_weighted_floor_is_not_zero_and_not_far_off():
    r = bench.floor_check("weighted", phases=2, seeds=20)
    assert r["min_diag"] > 0
    # n = 40: the root of a mean of 40 chi^2_6 / 6 has a relative std of sqrt(2 / 240) / 2 = 4.6 %,
    # so 15 % is three of those; measured 0.99 at n = 200 (1.21 before the half-step grid)
    assert abs(r["mahalanobis_sqrt"] - 1) < 0.15, r


def test_quantization_covariance_diagonal_is_sigma_q_and_whole_pixels_correlate():
    c = quantization_covariance("binary", 15, [[0.0, 0.0], [40.0, 0.0], [40.5, 0.3]])
    s = sigma_q_px("binary", 15)
    assert np.sqrt(np.diag(c)) == pytest.approx(s, rel=0.05)
    assert c[0, 2] == pytest.approx(c[0, 0], rel=1e-9)      # a whole number of pixels apart: identical errors
    assert abs(c[0, 4]) < 0.5 * c[0, 0]


def test_target_tolerance_is_validated():
    with pytest.raises(ParameterError, match="target_tolerance_m"):
        PoseOptions(target_tolerance_m=-1.0)
