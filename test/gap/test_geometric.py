"""The geometric effects' gap rules (issue 18, matrix rows of dropout, lens, vibration, drift):
a triangular drift's period, a correlation time judged with its standard error, a lens a
small target cannot show, held-out data that holds nothing to confirm, and a dropout's step
removed from the common mode before the other effects' direct estimates."""
import math
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal as ss

from vps_analysis.gap.diagnose import SCREEN_Z, FitContext, _held_shows, _known_cm, _sine_fit
from vps_centroid.geometry import Pose
from vps_centroid.sim.effects import lens_distortion as lens
from vps_centroid.sim.effects import vibration as vib
from vps_centroid.sim.effects.slow_drift import _refine
from vps_centroid.sim.scene import camera_for_radius
from vps_centroid.target import Target

FPS = 15.0
D = sys.modules["vps_analysis.gap.diagnose"]


def _blocked(v, n_blocks):
    blocks = np.repeat(np.arange(n_blocks), v.size // n_blocks)
    v = v.copy()
    for k in range(n_blocks):
        v[blocks == k] -= v[blocks == k].mean()
    return v, np.eye(n_blocks)[blocks]


def test_a_triangular_drifts_period_is_fitted_with_its_third_harmonic():
    # matrix row 63: the second generator's drift is a triangle, 67.2 s in 100 s with 25 s
    # blocks; a sine's period search lands 7 % long, the refinement within 1 %
    n = 1500
    t = np.arange(n) / FPS
    rng = np.random.default_rng(3)
    P = 67.2
    tri, B = _blocked(0.06 * ss.sawtooth(2 * np.pi * t / P, 0.5) + 0.0005 * rng.standard_normal(n), 4)
    grid = np.geomspace(2.5 / FPS, 4 * n / FPS, 500)
    T1, _, _ = _sine_fit(t, tri, grid, B)
    assert T1 / P - 1 > 0.05                              # the sine alone: the bias that failed
    T, rel = _refine(t, tri, B, T1)
    assert abs(T / P - 1) < 0.01 and 0 < rel < 0.01
    # a sine keeps its own period (not three times it, where its 3rd harmonic would sit)
    sin, B = _blocked(0.06 * np.sin(2 * np.pi * t / P + 1.0) + 0.0005 * rng.standard_normal(n), 4)
    T, _ = _refine(t, sin, B, _sine_fit(t, sin, grid, B)[0])
    assert abs(T / P - 1) < 0.002


def _fc_tau(se):
    return SimpleNamespace(tau_per_block=0.1, block_s=25.0, n_blocks=4, cycles_per_block=2.0, wobble_periods_s=[],
                           log_se=lambda name, params, key: se)


def test_a_correlation_time_within_its_error_of_the_limit_is_no_cannot_tell():
    # board_sync: tau 1.2 s fits 1.7-2.6 s against a tenth of a 25 s block (2.5 s)
    p = {"sigma_x_px": 0.02, "sigma_y_px": 0.02, "correlation_time_s": 2.6, "white_fraction": 0.0}
    assert vib._cannot_tell(p, _fc_tau(0.3)) is None       # 2.6 e^-0.6 = 1.4 s: within reach
    assert vib._cannot_tell(p, _fc_tau(float("nan")))      # no error known: the point value
    p["correlation_time_s"] = 11.6                          # a step soaked up: far beyond
    item = vib._cannot_tell(p, _fc_tau(0.3))
    assert item and "vibration" in item["effects"] and ">= 6.37 s" in item["reason"]


def test_a_parameters_standard_error_is_the_gaps_curvature():
    # a gap of N statistics, quadratic in log tau: N G is a chi-square, se = sqrt(1 / (N c))
    N, c, tau0 = 40, 5.0, 1.7
    sp = SimpleNamespace(names=[f"s{i}" for i in range(N)],
                         gap=lambda eff: 1.0 + c * math.log(dict(eff)["vibration"]["correlation_time_s"] / tau0) ** 2)
    fc = FitContext.__new__(FitContext)
    fc._ctx, fc.chosen = SimpleNamespace(spaces={"time_fit": sp}), []
    se = fc.log_se("vibration", {"correlation_time_s": tau0}, "correlation_time_s")
    assert se == pytest.approx(math.sqrt(1.0 / (N * c)), rel=1e-6)


def _lens_fc(rows, cols, radius_px=11.3, u=0.002):
    tgt = Target.from_dict({"rows": rows, "cols": cols, "pitch": 0.02, "radius": 0.005, "polarity": "bright"})
    cam = camera_for_radius(radius_px, tgt, width=640, height=480, distance_m=0.5)
    fc = FitContext.__new__(FitContext)
    fc._ctx = SimpleNamespace(baseline=SimpleNamespace(pose=Pose.facing(0.5)),
                              spaces={"all": SimpleNamespace(camera=cam, target=tgt, names=["spatial_rms"],
                                                             u=np.array([u]))})
    fc.screen_z = SCREEN_Z
    return fc


def test_a_lens_a_three_by_three_target_cannot_show_is_cannot_tell_with_the_target_that_would():
    # matrix row 2: k1 0.03 on 9 features of 11 px at VGA: the pose absorbs all but 0.0012 px
    fc = _lens_fc(3, 3)
    tgt = fc.target
    pts = fc.pose.apply(tgt.points())
    d = lens.LensDistortion(k1=0.03).distort(fc.camera).project(pts) - fc.camera.project(pts)
    ids = np.arange(9)
    left = fc.spatial_rms(fc.camera.project(pts) + d, ids)
    assert left < 0.002                                   # under the spatial statistics' resolution
    lim = lens._limit(fc, tgt)
    assert lim > lens.K1_MATTERS and lim == pytest.approx(SCREEN_Z * 0.002 * 0.03 / left, rel=0.05)
    item = lens._unseen(fc)
    assert item["effects"] == ["lens_distortion"] and "9 features" in item["reason"] and "6x6" in item["reason"]
    # the same circles as a 6x6 grid show k1 0.03 (the matrix's 6x6 rows name it)
    fc6 = _lens_fc(6, 6)
    assert lens._limit(fc6, fc6.target) < 0.03 and lens._unseen(fc6) is None


def _space(gap, floor_hi, names, z):
    return SimpleNamespace(gap=lambda eff: gap, floor_hi=floor_hi, names=names, model_vec=lambda eff: None,
                           z=lambda mv: np.array(z))


def test_held_out_data_at_the_floor_does_not_confirm_a_second_effect():
    # matrix row 60: a vibration of 0.0002 px fitted to what a dropout's box leaves of its
    # ramps; the held-out blocks hold no event and nothing of a vibration stands out
    names = ["cm_std_y", "adev_y_2", "dif_std_x"]
    ctx = SimpleNamespace(spaces={"time_held": _space(0.55, 1.1, names, [1.2, -0.8, 4.0])})
    assert not _held_shows("vibration", [("dropout", {})], ctx)
    ctx.spaces["time_held"] = _space(0.55, 1.1, names, [3.5, -0.8, 0.0])     # its own statistic out
    assert _held_shows("vibration", [("dropout", {})], ctx)
    ctx.spaces["time_held"] = _space(2.0, 1.1, names, [0.0, 0.0, 0.0])       # a gap left to explain
    assert _held_shows("vibration", [("dropout", {})], ctx)
    assert _held_shows("vibration", [], ctx)                                  # the first effect: screening


def test_a_dropouts_step_is_removed_from_the_common_mode_a_random_effect_is_not():
    n = 300
    step = np.zeros((n, 4, 2))
    step[100:200, :, 1] = -0.3

    class Px:
        def __init__(self, seed):
            self.rng = np.random.default_rng(seed)

        def displacement(self, name, params):
            return step if name == "dropout" else self.rng.standard_normal((n, 4, 2)) * 0.01
    sel = SimpleNamespace(features=(0, 1, 2, 3), blocks=((0, 150), (150, 300)))
    ctx = SimpleNamespace(sel={"all": sel}, spaces={"all": SimpleNamespace(proxies=[Px(0), Px(1), Px(2)],
                                                                            reps=[0, 1, 2])})
    assert _known_cm(ctx, [("vibration", {})], "all") is None
    cm = _known_cm(ctx, [("dropout", {}), ("vibration", {})], "all")
    want = np.concatenate([step[a:b, 0] - step[a:b, 0].mean(0) for a, b in sel.blocks])
    assert np.allclose(cm, want)


@pytest.mark.parametrize("rc,name", [((3, 3), "3x3"), ((6, 6), "6x6"), ((8, 10), "10x8")])
def test_the_lens_limit_per_target_size_falls_as_one_over_the_radius(rc, name):
    for r in (6.0, 10.0):
        fc = _lens_fc(*rc, radius_px=r)
        assert lens._limit(fc, fc.target) * r == pytest.approx(lens.LIMIT_K1_TIMES_RADIUS_PX[name], rel=0.03)


def test_a_vibration_the_recording_cannot_tell_is_dropped_for_the_step_it_soaked_up():
    # matrix row 50 (slow drift + a -0.3 px dropout, 100 s, 25 s blocks): a vibration with a
    # correlation time of 420 s was chosen second and carried the dropout's step; without it,
    # the drift refitted and the dropout added explain the data better
    from vps_analysis.gap.diagnose import EffectFit, _prune
    drift = {"amplitude_px": 0.055, "period_s": 46.2}
    v = {"sigma_x_px": 0.001, "sigma_y_px": 0.15, "correlation_time_s": 420.0, "white_fraction": 0.0}
    step = {"offset_y_px": -0.3, "start_s": 48.0, "duration_s": 18.2}

    def gap_of(effects):
        names = sorted(n for n, _ in effects)
        return {("slow_drift",): 40.0, ("slow_drift", "vibration"): 1.9, ("dropout", "slow_drift"): 0.3,
                ("dropout",): 60.0}.get(tuple(names), 100.0)

    def fit_eval(name, fixed, before):
        p = {"slow_drift": drift, "vibration": v, "dropout": step, "line_jitter": {"sigma_px": 0.0}}[name]
        split = "features" if name in ("slow_drift", "dropout") else "time"
        return EffectFit(name, p, before, gap_of(list(fixed) + [(name, p)]), 50.0, 0.5 if name == "dropout" else 49.0,
                         split)
    sp = SimpleNamespace(gap=gap_of, floor=0.25, floor_hi=0.6, names=["cm_std_y"], model_vec=lambda e: None,
                         z=lambda mv: np.array([9.0]))
    ctx = SimpleNamespace(rec=SimpleNamespace(fps=FPS, t_s=np.arange(1500) / FPS, n_frames=1500, ids=np.arange(36)),
                          sel={"all": SimpleNamespace(block_len=375)},
                          spaces={"all": sp, "both_held": sp, "features_held": sp, "time_held": sp})
    chosen = [fit_eval("slow_drift", [], 100.0), fit_eval("vibration", [("slow_drift", drift)], 40.0)]
    for c in chosen:
        c.selected = True
    selected = [(c.name, c.params) for c in chosen]
    out, combo, g = _prune(chosen, selected, 1.9, fit_eval, lambda e: False, sp, ctx, {}, {}, 4,
                           ["slow_drift", "vibration", "dropout", "line_jitter"])
    assert [e.name for e in out] == ["slow_drift", "dropout"] and g == 0.3 and not chosen[1].selected
    assert "refitted without vibration" in out[1].note
    # a vibration whose correlation time is well inside a block is kept
    v["correlation_time_s"] = 0.5
    chosen[1].selected = True
    out, combo, g = _prune(chosen, selected, 1.9, fit_eval, lambda e: False, sp, ctx, {}, {}, 4,
                           ["slow_drift", "vibration", "dropout"])
    assert [e.name for e in out] == ["slow_drift", "vibration"] and g == 1.9


def test_a_dropouts_offset_is_read_beside_the_time_blocks_offsets():
    # matrix row 60: -0.03 px from 4.67 s for 4.8 s of a 20 s recording in two 10 s blocks; the
    # common mode lost each block's mean, and the plain inside-minus-outside mean read -0.020
    from vps_centroid.sim.effects.dropout import _offset
    n = 300
    rng = np.random.default_rng(5)
    v = 0.0004 * rng.standard_normal(n)
    v[70:142] += -0.03
    dm, B = _blocked(v, 2)
    inside = np.zeros(n, bool)
    inside[70:142] = True
    assert dm[inside].mean() - dm[~inside].mean() == pytest.approx(-0.020, abs=0.001)
    assert _offset(dm, B, 70, 142) == pytest.approx(-0.03, abs=0.0003)
    # and where the step fills most of a block (row 75: 45 s of a 50 s block and beyond)
    v = 0.0004 * rng.standard_normal(3000)
    v[841:1516] += -0.1
    dm, B = _blocked(v, 4)
    assert _offset(dm, B, 841, 1516) == pytest.approx(-0.1, abs=0.001)
