"""The rule that names a periodic common-mode component (sync_wobble or slow_drift)."""
from types import SimpleNamespace

from vps_analysis.gap.diagnose import EffectFit, _periodic_choice, _reduction


def _ctx(floor=0.4, floor_hi=1.0):
    sp = SimpleNamespace(floor=floor, floor_hi=floor_hi)
    return SimpleNamespace(spaces={"time_held": sp, "features_held": sp})


def _fit(name, before, after):
    split = "time" if name == "sync_wobble" else "features"
    return EffectFit(name, {}, 100.0, 1.0, before, after, split)


def test_reduction_is_fraction_of_excess_over_floor():
    assert abs(_reduction(_fit("slow_drift", 100.4, 50.4), _ctx()) - 0.5) < 1e-12


def test_larger_heldout_reduction_wins_over_the_all_data_ranking():
    ctx = _ctx()
    w, d = _fit("sync_wobble", 200.0, 30.0), _fit("slow_drift", 200.0, 2.0)
    assert _periodic_choice(w, [w, d], ctx).name == "slow_drift"
    w, d = _fit("sync_wobble", 200.0, 2.0), _fit("slow_drift", 200.0, 30.0)
    assert _periodic_choice(d, [d, w], ctx).name == "sync_wobble"


def test_tie_at_the_floor_keeps_the_plainer_drift():
    ctx = _ctx()
    w, d = _fit("sync_wobble", 200.0, 0.3), _fit("slow_drift", 200.0, 0.9)
    assert _periodic_choice(w, [w, d], ctx).name == "slow_drift"


def test_no_competitor_keeps_the_best():
    ctx = _ctx()
    w = _fit("sync_wobble", 200.0, 30.0)
    assert _periodic_choice(w, [w, _fit("dropout", 5.0, 1.0)], ctx) is w


def test_a_period_at_a_waves_frame_alias_is_the_waves_own():
    from vps_analysis.gap.diagnose import _wave_alias
    # 27371 Hz at 15 frames/s advances 0.7333 cycle per frame: a 4 Hz (0.25 s) alias
    assert "frame alias" in _wave_alias(0.2501, 27371.0, 15.0)
    assert "harmonic 2" in _wave_alias(1.0 / 7.0, 27371.0, 15.0)     # 2 x 0.7333 -> 0.4667: 7 Hz
    assert _wave_alias(0.27, 27371.0, 15.0) == ""
    assert _wave_alias(5.0, 27371.0, 15.0) == ""
