"""The per-frame glue of the pose side rewritten without numpy dispatch (geometry's
quaternion and angle, BlockAverager.add's check) equals the array expressions it replaced,
to the bit, on random inputs (each branch taken)."""
import math

import numpy as np
import pytest

from vps_centroid.averaging import BlockAverager
from vps_centroid.errors import ParameterError
from vps_centroid.geometry import Pose, _quaternion_from_matrix_np, quaternion_from_matrix, rotation_about


def _old_angle(a: Pose, b: Pose) -> float:
    d = a.rotation.T @ b.rotation
    return float(np.arccos(np.clip((np.trace(d) - 1) / 2, -1.0, 1.0)))


def _rotations(rng, n):
    for _ in range(n):
        yield rotation_about(rng.normal(size=3), rng.uniform(0.0, math.pi))


def test_quaternion_equals_the_array_form_to_the_bit():
    rng = np.random.default_rng(14)
    branches = set()
    mats = list(_rotations(rng, 4000))
    mats += [rng.normal(size=(3, 3)) for _ in range(4000)]            # any matrix: the same arithmetic
    mats += [np.diag(d) for d in ([1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0], [1.0, 1.0, 1.0],
                                  [0.5, 0.5, 0.5], [-1.0, -1.0, -1.0])]  # ties
    for m in mats:
        tr = np.trace(m)
        branches.add(int(np.argmax([tr, m[0, 0], m[1, 1], m[2, 2]])))
        with np.errstate(invalid="ignore", divide="ignore"):
            ref = _quaternion_from_matrix_np(m)
        new = quaternion_from_matrix(m)
        assert new.dtype == ref.dtype and new.shape == (4,)
        assert np.array_equal(new, ref, equal_nan=True), (m, new, ref)
        assert np.array_equal(np.signbit(new), np.signbit(ref))
    assert branches == {0, 1, 2, 3}


def test_quaternion_of_a_non_finite_matrix_takes_the_array_form():
    m = np.eye(3)
    m[0, 0] = np.nan
    with np.errstate(invalid="ignore"):
        assert np.array_equal(quaternion_from_matrix(m), _quaternion_from_matrix_np(m), equal_nan=True)


def test_angle_to_equals_the_array_form_to_the_bit():
    rng = np.random.default_rng(15)
    t = np.zeros(3)
    rots = list(_rotations(rng, 3000))
    n_small = 0
    for i, r in enumerate(rots):
        a = Pose(r, t)
        # near (the move test's range: 1e-9 .. 1e-2 rad, where the clip can act) and far
        for b_rot in (r @ rotation_about(rng.normal(size=3), 10.0 ** rng.uniform(-9, -2)), rots[i - 1], r):
            b = Pose(b_rot, t)
            assert a.angle_to(b) == _old_angle(a, b)
            n_small += _old_angle(a, b) < 1e-2
    assert n_small > 3000


def test_block_averager_add_check_unchanged():
    rng = np.random.default_rng(16)
    for _ in range(3000):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q * (1.0 + rng.choice([0.0, 1e-7, 9.9e-7, 1.01e-6, 1e-3]) * rng.choice([-1, 1]))
        old_ok = math.isclose(float(np.linalg.norm(q)), 1.0, abs_tol=1e-6)
        b = BlockAverager(3)
        if old_ok:
            assert b.add(np.zeros(3), q) is None and len(b) == 1
        else:
            with pytest.raises(ParameterError):
                b.add(np.zeros(3), q)
    for bad in (np.array([np.nan, 0, 0]), np.array([np.inf, 0, 0])):
        with pytest.raises(ParameterError):
            BlockAverager(3).add(bad, np.array([0.0, 0.0, 0.0, 1.0]))
