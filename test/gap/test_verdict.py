"""The one verdict, and the quantization-aware baseline noise it rests on."""
import math

import numpy as np
import pytest

from vps_analysis.gap.baseline import latent_noise, quantized_moments
from vps_analysis.gap.signature import flog
from vps_analysis.gap.verdict import VERDICTS, check_outputs, decide, parse, sentence


def test_decide_covers_the_five_verdicts():
    c = [{"effects": ["sync_wobble"], "reason": "too short", "frames_needed": 330, "seconds_needed": 22.0}]
    assert decide([], 0.5, 0.5, 1.0, []) == "no gap"
    assert decide([], 50.0, 50.0, 1.0, []) == "unexplained"
    assert decide(["line_jitter"], 50.0, 0.9, 1.0, []) == "explained"
    assert decide(["line_jitter"], 50.0, 3.0, 1.0, []) == "partly explained"
    # 99 % of the way to the floor, nothing left beyond 3 standard errors: explained
    assert decide(["vibration"], 679.0, 1.29, 1.18, [], heldout_floor=0.49, remaining=[]) == "explained"
    assert decide(["vibration"], 679.0, 1.29, 1.18, [], heldout_floor=0.49,
                  remaining=[{"words": "x", "stage": "s"}]) == "partly explained"
    assert decide(["vibration"], 20.0, 3.0, 1.18, [], heldout_floor=0.49, remaining=[]) == "partly explained"
    assert decide(["line_jitter"], 50.0, 0.9, 1.0, c) == "cannot tell"
    for v in VERDICTS:
        s = sentence(v, ["line_jitter"], cannot=c)
        assert parse(s) == v and parse("verdict: " + s) == v
    assert "330 frames (22 s)" in sentence("cannot tell", [], cannot=c)


def test_check_outputs_finds_disagreement():
    d = {"verdict": "explained", "verdict_text": "explained by line_jitter", "unexplained": False}
    good_cli = "verdict: explained by line_jitter\n  gap 10 -> 1\n"
    assert check_outputs(good_cli, d, "**Verdict: explained by line_jitter**\n", "<b>Verdict: explained by line_jitter</b>") == []
    assert check_outputs("verdict: no gap: ...\n", d)
    assert check_outputs(good_cli + "unexplained: True\n", d)
    assert check_outputs(good_cli, d, "Verdict: partly explained by line_jitter; ...")
    assert check_outputs(good_cli, dict(d, unexplained=True))


@pytest.mark.parametrize("mu,sigma", [(30.0, 0.398), (220.0, 0.208), (30.3, 0.2), (254.6, 1.0), (255.0, 1.0),
                                      (40.0, 0.7), (128.5, 1.5)])
def test_quantized_moments_match_monte_carlo_and_invert(mu, sigma):
    rng = np.random.default_rng(1)
    q = np.clip(np.rint(mu + sigma * rng.standard_normal(2_000_000)), 0, 255)
    m, v = quantized_moments(mu, sigma)
    # Monte Carlo standard errors: sigma_q / sqrt(n) for the mean, ~ sqrt(2 / n) v for the variance
    assert abs(m - q.mean()) < 5 * math.sqrt(q.var() / q.size) + 1e-12
    assert abs(v - q.var()) < 5 * math.sqrt(2.0 / q.size) * q.var() + 1e-12
    lv, s = latent_noise(m, v)
    assert abs(s - sigma) < 1e-3 * sigma and abs(lv - mu) < 1e-3


def test_faint_noise_is_not_variance_minus_a_twelfth():
    # board_sync's circles: 0.208 gray at a whole level rounds to a variance of 0.016 < 1/12
    m, v = quantized_moments(220.0, 0.208)
    assert v < 1 / 12
    assert abs(latent_noise(m, v)[1] - 0.208) < 1e-4


def test_saturated_region_has_no_noise():
    assert latent_noise(255.0, 0.0) == (255.0, 0.0)
    assert quantized_moments(255.0, 0.0) == (255.0, 0.0)


def test_a_predicted_zero_is_a_floor_not_a_division():
    # a saturated circle's noise (0) against a recording's 0.13 gray: a finite ratio
    assert math.isfinite(flog("noise_circle", 0.0))
    assert math.exp(flog("noise_circle", 0.13) - flog("noise_circle", 0.0)) < 20
    # far above the floor the log is the plain log
    assert abs(flog("std_x", 0.003) - math.log(0.003)) < 1e-3


def test_a_tie_reaches_every_output_as_one_cannot_tell(tmp_path):
    """A tie the physics cannot decide goes through the one-verdict path: CLI line, JSON and
    gap.md / gap.html state the same ``cannot tell`` sentence, with the length that would do."""
    from vps_analysis.commands.gap import cli_lines
    from vps_analysis.gap.diagnose import Diagnosis, EffectFit, _tie_items
    from vps_analysis.gap.report import write_report

    w = EffectFit("sync_wobble", {"amplitude_x_px": 0.06, "amplitude_y_px": 0.001, "period_s": 20.9,
                                  "amplitude_kind": "peak"}, 395.0, 178.02, 300.0, 120.0, "time", selected=True)
    dr = EffectFit("slow_drift", {"amplitude_px": 0.06, "period_s": 21.0, "amplitude_kind": "peak"}, 395.0, 178.14,
                   290.0, 118.0, "features")
    cannot = _tie_items([("sync_wobble", "slow_drift", 0.12, 0.8, 2400.0, True)], ["sync_wobble"], 15.0, 750)
    v = decide(["sync_wobble"], 300.0, 1.4, 2.0, cannot, heldout_floor=0.5)
    d = Diagnosis(where=[], effects=[w, dr], diagnosis=["sync_wobble"], unexplained=False, floor=0.5, gap=395.0,
                  gap_after=178.02, heldout={"split": "x", "gap_before": 300.0, "gap_after": 1.4, "floor": 0.5,
                                             "floor_hi": 2.0},
                  not_identifiable={}, confounders=[], remaining=[], baseline={}, verdict=v,
                  verdict_text=sentence(v, ["sync_wobble"], cannot=cannot), cannot_tell=cannot)
    res = d.to_dict()
    write_report(res, {}, tmp_path, fps=15.0)
    problems = check_outputs("\n".join(cli_lines(d, res)), res, (tmp_path / "gap.md").read_text(),
                             (tmp_path / "gap.html").read_text())
    assert problems == []
    assert res["verdict"] == "cannot tell" and "2400 frames (160 s)" in res["verdict_text"]
    assert "sync_wobble and slow_drift fit this recording equally" in res["verdict_text"]
