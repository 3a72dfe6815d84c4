"""The rules that name what the data cannot rank: sync_wobble vs slow_drift by physics
(period range, axes, waveform), and what a short recording cannot tell."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from vps_analysis.gap.diagnose import (
    DRIFT_MIN_S,
    TIE_Z,
    WOBBLE_MAX_S,
    Y_H2_MAX,
    EffectFit,
    _cannot_tell,
    _harmonics,
    _line_coherence,
    _line_first,
    _periodic_choice,
    _periodic_physics,
    _reduction,
    _tie,
    _tie_items,
    _wave_alias,
    _wobble_waveform,
)
from vps_analysis.gap.signature import Selection
from vps_analysis.gap.verdict import decide, parse, sentence

FPS = 15.0


def _ctx(shift, n=750, floor=0.4, floor_hi=1.0, noise=0.0005, seed=0):
    """A context whose recording's 36 features all move by ``shift(t)`` (F, 2) plus white noise."""
    t = np.arange(n) / FPS
    rng = np.random.default_rng(seed)
    xy = shift(t)[:, None, :] + noise * rng.standard_normal((n, 36, 2))
    rec = SimpleNamespace(xy=xy, t_s=t, n_frames=n, ids=np.arange(36), fps=FPS)
    sp = SimpleNamespace(floor=floor, floor_hi=floor_hi, names=["cm_std_x", "cm_std_y"],
                         base_vec=np.log([noise / 6, noise / 6]))
    sel = {"all": Selection(((0, n // 2), (n // 2, n)), tuple(range(36)))}
    return SimpleNamespace(rec=rec, sel=sel, spaces={"all": sp, "time_held": sp, "features_held": sp},
                           A=tuple(range(0, 36, 2)))


def _fit(name, period, before=200.0, after=1.0):
    split = "time" if name == "sync_wobble" else "features"
    p = {"period_s": period, "amplitude_x_px": 0.01, "amplitude_y_px": 0.0, "amplitude_px": 0.01}
    return EffectFit(name, p, 100.0, 1.0, before, after, split)


def _sine(P, ax=0.01, ay=0.0):
    return lambda t: np.stack([ax * np.sin(2 * math.pi * t / P + 0.3), ay * np.sin(2 * math.pi * t / P + 0.3)], 1)


def _triangle(P, a=0.05):
    def f(t):
        ph = (t / P + 0.17) % 1.0
        return np.stack([a * (4 * np.abs(ph - 0.5) - 1.0), 0 * t], 1)
    return f


def _choose(shift, P):
    ctx = _ctx(shift)
    w, d = _fit("sync_wobble", P), _fit("slow_drift", P)
    # the all-data ranking puts the drift first (as a tie-break would): physics must decide
    return _periodic_choice(d, [d, w], ctx).name


def test_reduction_is_fraction_of_excess_over_floor():
    assert abs(_reduction(_fit("slow_drift", 20.0, 100.4, 50.4), _ctx(_sine(5.0))) - 0.5) < 1e-12


@pytest.mark.parametrize("P", [2.0, 4.0, 10.0])
def test_a_sinusoid_of_seconds_is_a_wobble_even_in_x_only(P):
    assert P < DRIFT_MIN_S
    assert _choose(_sine(P), P) == "sync_wobble"


def test_minutes_long_period_is_a_drift():
    assert _choose(_sine(45.0), 45.0) == "slow_drift"
    assert 45.0 > WOBBLE_MAX_S


def test_between_the_ranges_y_motion_makes_a_wobble():
    assert _choose(_sine(23.0, 0.01, 0.008), 23.0) == "sync_wobble"


def test_between_the_ranges_a_triangle_is_a_drift():
    # a sinusoidal wobble with a strong 2nd harmonic (the second generator's) stays a wobble
    def wob(t):
        w = 2 * math.pi * t / 18.0
        return np.stack([0.01 * (np.sin(w) + 0.3 * np.sin(2 * w + 0.7)), 0 * t], 1)
    assert _choose(_triangle(23.0), 23.0) == "slow_drift"
    assert _choose(wob, 18.0) == "sync_wobble"


def test_no_competitor_keeps_the_best():
    ctx = _ctx(_sine(5.0))
    w = _fit("sync_wobble", 5.0)
    assert _periodic_choice(w, [w, EffectFit("dropout", {}, 5.0, 1.0, 5.0, 1.0, "features")], ctx) is w


def test_a_period_longer_than_half_a_block_cannot_be_told():
    ctx = _ctx(_sine(5.0), n=150)                     # 10 s, two blocks of 5 s
    w = _fit("sync_wobble", 5.0)
    c = _cannot_tell([w], [w], ctx, FPS, 2, {}, ["lens_distortion"], True)
    assert len(c) == 1 and "sync_wobble" in c[0]["effects"]
    # two blocks, each holding 2 cycles of 5 s (+10 %): 22 s = 330 frames
    assert c[0]["frames_needed"] == 330
    assert _cannot_tell([_fit("sync_wobble", 2.0)], [], ctx, FPS, 2, {}, ["lens_distortion"], True) == []


def test_slow_vibration_cannot_be_told_from_a_wobble():
    ctx = _ctx(_sine(5.0), n=150)
    v = EffectFit("vibration", {"sigma_x_px": 0.01, "sigma_y_px": 0.01, "correlation_time_s": 0.7}, 1, 1, 1, 1,
                  "time")
    c = _cannot_tell([v], [v], ctx, FPS, 2, {}, ["lens_distortion"], True)
    assert c and c[0]["seconds_needed"] > 10.0
    v.params["correlation_time_s"] = 0.1
    assert _cannot_tell([v], [v], ctx, FPS, 2, {}, ["lens_distortion"], True) == []


def test_too_few_features_for_a_lens_is_cannot_tell():
    ctx = _ctx(_sine(5.0))
    ctx.rec.ids, ctx.A = np.arange(9), tuple(range(0, 9, 2))           # a 3 x 3 target: 5 / 4 per colour
    c = _cannot_tell([], [], ctx, FPS, 2, {"spatial_rms": 8.0}, [], True)
    assert c and c[0]["effects"] == ["lens_distortion"]
    assert _cannot_tell([], [], ctx, FPS, 2, {"spatial_rms": 1.0}, [], True) == []
    ctx.rec.ids, ctx.A = np.arange(36), tuple(range(0, 36, 2))
    assert _cannot_tell([], [], ctx, FPS, 2, {"spatial_rms": 8.0}, [], True) == []


def test_a_period_at_a_waves_frame_alias_is_the_waves_own():
    # 27371 Hz at 15 frames/s advances 0.7333 cycle per frame: a 4 Hz (0.25 s) alias
    assert "frame alias" in _wave_alias(0.2501, 27371.0, 15.0)
    assert "harmonic 2" in _wave_alias(1.0 / 7.0, 27371.0, 15.0)     # 2 x 0.7333 -> 0.4667: 7 Hz
    assert _wave_alias(0.27, 27371.0, 15.0) == ""
    assert _wave_alias(5.0, 27371.0, 15.0) == ""


def _held(pred, rec, u=1.0, base_z=5.0):
    """A held-out space whose model vector is ``pred[effect name]`` (the fixed effects ignored;
    without an effect the baseline is ``base_z`` off in every statistic)."""
    def model_vec(effects):
        return pred[effects[-1][0]] if effects else rec - base_z * u
    sp = SimpleNamespace(model_vec=model_vec, z=lambda m: (rec - m) / u, floor=0.4, floor_hi=1.0)
    sp.gap = lambda effects: float(np.mean(sp.z(sp.model_vec(effects)) ** 2))
    return sp


def test_two_candidates_that_fit_the_held_out_data_alike_tie():
    rng = np.random.default_rng(3)
    rec = rng.standard_normal(40)
    a, b = _fit("sync_wobble", 21.0), _fit("slow_drift", 21.0)
    ctx = SimpleNamespace(rec=SimpleNamespace(n_frames=750))
    # the two models' predictions differ by 0.05 z per statistic: far inside the recording's noise
    ctx.spaces = {"both_held": _held({"sync_wobble": rec + 0.05, "slow_drift": rec - 0.05 * np.sign(rec)}, rec)}
    tie, d, s, need = _tie(a, b, [], ctx)
    assert tie and abs(d) <= TIE_Z * s
    # standard error of the difference: 2 sqrt(sum (za - zb)^2) / N
    za, zb = -0.05 * np.ones(40), 0.05 * np.sign(rec)
    assert s == pytest.approx(2 * math.sqrt(np.sum((za - zb) ** 2)) / 40)
    # one model off by 3 z in every statistic: no tie, and the better one is clear
    ctx.spaces = {"both_held": _held({"sync_wobble": rec, "slow_drift": rec + 3.0}, rec)}
    tie, d, s, need = _tie(a, b, [], ctx)
    assert not tie and d == pytest.approx(9.0) and d / s == pytest.approx(3.0 * math.sqrt(40) / 2)


def test_the_length_a_tie_needs_scales_as_the_square_of_its_shortfall():
    rec = np.zeros(40)
    ctx = SimpleNamespace(rec=SimpleNamespace(n_frames=750))
    # z differs by 0.1 in every statistic with the same sign: d = 0.01, s = 2 * 0.1 * sqrt(40) / 40
    ctx.spaces = {"both_held": _held({"sync_wobble": rec, "slow_drift": rec + 0.1}, rec)}
    tie, d, s, need = _tie(_fit("sync_wobble", 21.0), _fit("slow_drift", 21.0), [], ctx)
    r = d / s
    assert tie and need == pytest.approx(750 * (TIE_Z / r) ** 2)


def _ctx_with(shift, fixed_disp, n=750):
    ctx = _ctx(shift, n=n)
    px = SimpleNamespace(displacement=lambda name, params: fixed_disp)
    ctx.spaces["all"].reps, ctx.spaces["all"].proxies = [None, None], [px, px]
    return ctx


def test_the_physics_reads_the_common_mode_without_the_other_chosen_effects():
    # a 21 s triangle in x and a dropout's -1 px step in y: the triangle's 3rd harmonic says
    # drift whether the dropout is removed or not (the waveform is read first, and a step in y
    # is no wobble's y motion)
    n = 750
    t = np.arange(n) / FPS
    step = np.zeros((n, 36, 2))
    step[(t >= 27.0) & (t < 35.0), :, 1] = -1.0
    tri = _triangle(21.0, 0.06)

    def shift(t_):
        return tri(t_) + step[:, 0, :]
    ctx = _ctx_with(shift, step, n)
    assert _periodic_physics(ctx, 21.0) == "drift"
    assert _periodic_physics(ctx, 21.0, [("dropout", {})]) == "drift"
    # a sine in x beside the unremoved step: the step makes no wobble, and nothing decides
    ctx = _ctx_with(lambda t_: _sine(21.0, 0.06)(t_) + step[:, 0, :], step, n)
    assert _periodic_physics(ctx, 21.0) == ""
    # a sine in y removed with the other chosen effects (their common mode is not the
    # periodic component's): with it, y says wobble; without it, nothing decides
    ysine = np.zeros((n, 36, 2))
    ysine[:, :, 1] = 0.05 * np.sin(2 * math.pi * t / 21.0)[:, None]
    ctx = _ctx_with(lambda t_: _sine(21.0, 0.06)(t_) + ysine[:, 0, :], ysine, n)
    assert _periodic_physics(ctx, 21.0) == "wobble"
    assert _periodic_physics(ctx, 21.0, [("dropout", {})]) == ""
    # a pure sinusoid between the ranges in x: the physics cannot decide
    ctx = _ctx_with(_sine(21.0, 0.06), np.zeros((n, 36, 2)), n)
    assert _periodic_physics(ctx, 21.0, [("dropout", {})]) == ""


def test_a_leftover_step_in_y_is_no_wobble():
    # pair_drift_dropout: the dropout fit fell 24 % short (-0.76 px for -1), so with it removed
    # the common mode still holds a -0.24 px step in y (27-35 s) beside the 21 s triangle in x.
    # The step reads at 21 s as a y fundamental 1.3x x's, but with a 2nd harmonic 0.54 of it:
    # a step, not a sine; the triangle's 3rd harmonic (1/9) decides: a drift
    n = 750
    t = np.arange(n) / FPS
    left = np.zeros((n, 2))
    left[(t >= 27.0) & (t < 35.0), 1] = -0.24
    tri = _triangle(21.0, 0.06)
    ctx = _ctx_with(lambda t_: tri(t_) + left, np.zeros((n, 36, 2)), n)
    hx, hy, se = _harmonics(ctx, 21.0)
    assert hy[0] > 0.3 * hx[0] and hy[1] > Y_H2_MAX * hy[0]        # what fired the y test before
    assert not _wobble_waveform(hy, se)
    assert _periodic_physics(ctx, 21.0) == "drift"
    # with a sine in x the step alone no longer makes a wobble: the physics cannot decide
    ctx = _ctx_with(lambda t_: _sine(21.0, 0.06)(t_) + left, np.zeros((n, 36, 2)), n)
    assert _periodic_physics(ctx, 21.0) == ""
    # a 10 s step (5-15 s) has a 3rd harmonic instead (0.29 of its fundamental): no wobble either
    left[:] = 0.0
    left[(t >= 5.0) & (t < 15.0), 1] = -0.24
    ctx = _ctx_with(lambda t_: _sine(21.0, 0.06)(t_) + left, np.zeros((n, 36, 2)), n)
    assert _periodic_physics(ctx, 21.0) == ""
    # a wobble's y, a sine with the second generator's 30 % 2nd harmonic, is one
    def wob(t_):
        w = 2 * math.pi * t_ / 21.0
        y = 0.03 * (np.sin(w) + 0.3 * np.sin(2 * w + 0.7))
        return np.stack([0.06 * np.sin(w), y], 1)
    ctx = _ctx_with(wob, np.zeros((n, 36, 2)), n)
    assert _wobble_waveform(*_harmonics(ctx, 21.0)[1:])
    assert _periodic_physics(ctx, 21.0) == "wobble"


def test_a_tie_the_physics_cannot_decide_is_cannot_tell_with_the_length():
    ties = [("sync_wobble", "slow_drift", 0.12, 0.9, 3000.0, True)]
    c = _tie_items(ties, ["sync_wobble", "dropout"], 15.0, 750)
    assert len(c) == 1 and c[0]["effects"] == ["sync_wobble", "slow_drift"]
    assert c[0]["frames_needed"] == 3000 and c[0]["seconds_needed"] == pytest.approx(200.0)
    v = decide(["sync_wobble", "dropout"], 395.0, 1.43, 2.0, c)
    assert v == "cannot tell"
    text = sentence(v, ["sync_wobble", "dropout"], cannot=c)
    assert parse(text) == "cannot tell" and "sync_wobble and slow_drift" in text and "3000 frames (200 s)" in text
    # the tie's loser chosen after all (a swap), or the winner dropped: no item
    assert _tie_items(ties, ["slow_drift", "dropout"], 15.0, 750) == []
    assert _tie_items(ties, ["sync_wobble", "slow_drift"], 15.0, 750) == []


def test_a_wobble_is_a_spectral_line_and_band_limited_motion_is_not():
    from scipy import signal
    n = 750
    ctx = _ctx(_sine(0.66, 0.01, 0.008), n=n)
    ctx.sel["time_held"] = Selection(((n // 2, n),), tuple(range(36)))
    R, K = _line_coherence(ctx, 0.66)
    assert K == 8 and R > 0.9
    # the test set's vibration: 4th-order Butterworth band 0.3-2 Hz, its strongest bin near 0.66 s
    b, a = signal.butter(4, [0.3 / 7.5, 2.0 / 7.5], btype="band")
    rs = []
    for seed in range(8):
        v = signal.filtfilt(b, a, np.random.default_rng(seed).standard_normal((n + 400, 2)), axis=0)[200:-200]
        v = 0.012 * v / v.std(0)
        ctx = _ctx(lambda t_, v=v: v, n=n, seed=seed)
        ctx.sel["time_held"] = Selection(((n // 2, n),), tuple(range(36)))
        rs.append(_line_coherence(ctx, 0.66)[0])
    # random motion: 1/K on average (K = 8)
    assert np.median(rs) < 0.35 and np.mean(rs) < 0.3


def test_a_pair_sharing_a_split_is_judged_on_that_splits_held_out_data():
    rec = np.zeros(40)
    ctx = SimpleNamespace(rec=SimpleNamespace(n_frames=300))
    v = EffectFit("vibration", {}, 1.0, 1.0, 1.0, 1.0, "time")
    ctx.spaces = {"time_held": _held({"sync_wobble": rec, "vibration": rec + 3.0}, rec)}
    tie, d, s, _ = _tie(_fit("sync_wobble", 2.0), v, [], ctx)
    assert not tie and d == pytest.approx(9.0)


def test_held_out_data_without_the_effect_tells_nothing():
    # the held-out part holds no excess (a dropout in the fit blocks only): no tie, the ranking stands
    rec = np.zeros(40)
    ctx = SimpleNamespace(rec=SimpleNamespace(n_frames=300))
    ctx.spaces = {"both_held": _held({"sync_wobble": rec, "slow_drift": rec}, rec, base_z=0.3)}
    tie, d, s, need = _tie(_fit("sync_wobble", 21.0), _fit("slow_drift", 21.0), [], ctx)
    assert not tie and d == 0.0 and math.isnan(need)


def test_a_wobble_soaked_up_by_a_vibration_is_refitted_line_first():
    # camera_sync at 1,500 frames: the vibration, chosen first, stretched its correlation time
    # to 3.1 s and carried the 5 s wobble's y; refitted line first, the wobble takes the line
    def ef(name, params, gap):
        return EffectFit(name, params, 0.0, gap, 0.0, 0.0, "time")
    vib = ef("vibration", {"sigma_y_px": 0.0154, "correlation_time_s": 3.1}, 38.0)
    lj = ef("line_jitter", {"sigma_px": 0.025}, 38.0)
    wob = ef("sync_wobble", {"amplitude_y_px": 0.0, "period_s": 5.0}, 26.0)
    chosen = [vib, lj, wob]
    selected = [(e.name, e.params) for e in chosen]
    refit = {"sync_wobble": {"amplitude_y_px": 0.0125, "period_s": 5.0},
             "vibration": {"sigma_y_px": 0.008, "correlation_time_s": 0.0},
             "line_jitter": {"sigma_px": 0.03}}

    def gap_of(effects):
        d = dict(effects)
        ay = d.get("sync_wobble", {}).get("amplitude_y_px")
        lj_ = 0.5 if d.get("line_jitter", {}).get("sigma_px") == 0.03 else 0.0
        return 3.0 - lj_ if ay == 0.0125 and "vibration" in d else 27.0 if ay == 0.001 else 26.0
    calls = []

    def fit_eval(name, fixed, before):
        calls.append((name, [n for n, _ in fixed]))
        return ef(name, refit[name], gap_of(fixed + [(name, refit[name])]))
    sp = SimpleNamespace(gap=gap_of)
    ctx = SimpleNamespace(spaces={"time_held": sp})
    fits = {}
    out, combo, g = _line_first(chosen, selected, 26.0, fit_eval, lambda e: False, sp, ctx, fits)
    # the wobble without the vibration first, then the vibration given it, then the wobble
    # again, then the line jitter once given the new pair (it was fitted beside the stretched
    # vibration: 0.025 against 0.03)
    assert calls == [("sync_wobble", ["line_jitter"]), ("vibration", ["line_jitter", "sync_wobble"]),
                     ("sync_wobble", ["line_jitter", "vibration"]), ("line_jitter", ["vibration", "sync_wobble"])]
    assert [e.name for e in out] == ["vibration", "line_jitter", "sync_wobble"] and g == 2.5
    assert dict(combo)["sync_wobble"]["amplitude_y_px"] == 0.0125 and not wob.selected and out[2].selected
    assert dict(combo)["line_jitter"]["sigma_px"] == 0.03 and out[1].selected and not lj.selected
    assert "after the spectral line first" in out[1].note
    # a refit of the others that fits worse is not kept
    refit["line_jitter"] = {"sigma_px": 0.02}
    lj.selected = True
    out, combo, g = _line_first([vib, lj, wob], selected, 26.0, fit_eval, lambda e: False, sp, ctx, {})
    assert out[1] is lj and dict(combo)["line_jitter"]["sigma_px"] == 0.025 and g == 3.0
    # when the line-first order fits worse, the chosen order stands
    refit["sync_wobble"] = {"amplitude_y_px": 0.001, "period_s": 5.0}
    chosen2 = [vib, lj, wob]
    out, combo, g = _line_first(chosen2, selected, 26.0, fit_eval, lambda e: False, sp, ctx, {})
    assert out is chosen2 and combo is selected and g == 26.0
    # no vibration chosen: nothing to do
    assert _line_first([lj, wob], selected[1:], 26.0, fit_eval, lambda e: False, sp, ctx, {})[2] == 26.0


def test_a_fits_objective_takes_the_effects_change_from_fewer_replicas(monkeypatch):
    # model_vec(effects, n_reps): the effect's change over the first n_reps replicas (each with
    # and without it: common random numbers), added to the mean of all R replicas
    import sys
    dg = sys.modules[EffectFit.__module__]           # the module (the package exports the function)
    R, F = 6, 4
    rng = np.random.default_rng(1)
    reps = [SimpleNamespace(xy=rng.normal(size=(F, 2, 2)), area=None) for _ in range(R)]
    sc = 1.0 + np.arange(R)                                   # replica k's displacement (k + 1) * 0.1

    class Px:
        def __init__(self, k):
            self.k = k

        def displacement(self, name, params):
            return np.full((F, 2, 2), params["sigma_px"] * sc[self.k])

    def sig(obs, sel, camera, target, xy=None, **kw):
        v = obs.xy if xy is None else xy
        return {"m": float(v.mean()), "s": float(v.std())}
    monkeypatch.setattr(dg, "signature", sig)
    sp = object.__new__(dg.GapSpace)
    sp.reps, sp.proxies, sp.signal, sp.sel, sp.camera, sp.target = reps, [Px(k) for k in range(R)], None, None, None, None
    sp.rep_base = [sig(r, None, None, None) for r in reps]
    sp.names = ["m", "s"]
    sp.rep_vecs = np.array([[b["m"], b["s"]] for b in sp.rep_base])
    sp.base_vec = sp.rep_vecs.mean(0)
    eff = [("line_jitter", {"sigma_px": 0.1})]
    full = sp.model_vec(eff)
    assert np.allclose(full, [np.mean([b["m"] + 0.1 * sc[k] for k, b in enumerate(sp.rep_base)]), sp.base_vec[1]],
                       rtol=0, atol=1e-12)
    assert np.allclose(sp.model_vec(eff, R), full, rtol=0, atol=1e-12)
    three = sp.model_vec(eff, 3)
    # the mean of the first three displacements (0.1 x 2), the baseline's own mean of all six
    assert math.isclose(three[0], sp.base_vec[0] + 0.2, abs_tol=1e-12)
    assert math.isclose(three[1], sp.base_vec[1], abs_tol=1e-12) and not math.isclose(three[0], full[0], abs_tol=1e-3)
    assert sp.model_vec([], 3) is sp.base_vec
