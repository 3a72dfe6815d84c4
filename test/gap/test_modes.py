"""Residual mode decomposition against motions of known mode, point and period (none of them
catalogue effects), on positions with the baseline's own noise."""
import math

import numpy as np
import pytest

from vps_analysis.gap.diagnose import _sine_fit
from vps_analysis.gap.modes import decompose, mode_sentence

FPS, F = 15.0, 300
T = np.arange(F) / FPS
GX, GY = np.meshgrid(np.arange(6) * 30.0 + 85, np.arange(6) * 30.0 + 45)
REF = np.stack([GX.ravel(), GY.ravel()], 1)
NOISE = 0.003                                      # px per feature and frame (a weighted centroid, r = 8 px)


def _noise(rng):
    return NOISE * rng.standard_normal((F, REF.shape[0], 2))


def _motion(kind, P, amp, point):
    a = amp * np.sin(2 * math.pi * T / P + 0.4)[:, None]
    d = np.zeros((F, REF.shape[0], 2))
    X, Y = REF[:, 0] - point[0], REF[:, 1] - point[1]
    if kind == "rotation":
        d[..., 0], d[..., 1] = -a * Y, a * X
    elif kind == "scale":
        d[..., 0], d[..., 1] = a * X, a * Y
    elif kind == "row shift":
        d[..., 0] = a * (REF[:, 1] - 120.0)
    elif kind == "translation":
        d[..., 0] = a * 50.0
    return d


def _run(kind, P, amp=2e-4, point=(160.0, 120.0), seed=0):
    rng = np.random.default_rng(seed)
    rec = REF + _motion(kind, P, amp, point) + _noise(rng)
    reps = [REF + _noise(rng) for _ in range(3)]
    return decompose(rec, reps, T, [(0, F // 2), (F // 2, F)], REF, 8.0, lambda t, v, p: _sine_fit(t, v, p))


@pytest.mark.parametrize("kind,P,point", [("rotation", 6.8, (140.0, 100.0)), ("scale", 3.7, (170.0, 130.0)),
                                          ("row shift", 2.6, (160.0, 120.0)), ("translation", 4.0, (0, 0))])
def test_each_mode_is_named_with_its_share_period_and_point(kind, P, point):
    m = _run(kind, P, point=point)
    assert m["top"] == kind and m["shares"][kind] >= 0.8, m["shares"]
    assert abs(m["period_s"][kind] / P - 1) < 0.05
    if kind in ("rotation", "scale"):
        got = m["rotation_point" if kind == "rotation" else "scale_point"]
        assert np.hypot(got[0] - point[0], got[1] - point[1]) < 3.0, got
        assert f"about ({point[0]:.0f}, {point[1]:.0f}) px" in mode_sentence(m)
    assert mode_sentence(m).startswith(f"the residual is {100 * m['shares'][kind]:.0f} %")


def test_noise_alone_has_no_excess_to_speak_of():
    rng = np.random.default_rng(5)
    m = decompose(REF + _noise(rng), [REF + _noise(rng) for _ in range(3)], T, [(0, F // 2), (F // 2, F)], REF, 8.0,
                  lambda t, v, p: _sine_fit(t, v, p))
    # the baseline's noise is per feature: its excess over the replicas is a few percent of it
    total_noise = NOISE ** 2 * F * REF.shape[0] * 2
    assert m["excess_energy"] < 0.1 * total_noise
