"""The gap diagnosis names a breathing defocus in a recording of the second generator (a
pillbox PSF whose radius breathes, its own model; not the catalogue's Gaussian) at
magnitudes it is not told, read from the circles' areas; and the catalogue's convention for a
pillbox (R / sqrt(3)) against the generator's numerical area equivalent."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, _area_equivalent_sigma, diagnose_recording, generate, heldout_fall  # noqa: E402

from vps_centroid.sim.effects.defocus import pillbox_sigma_px  # noqa: E402


@pytest.mark.parametrize("radius_psf", [0.8, 1.6, 2.4])
def test_pillbox_convention_moves_the_area_as_the_generators_numerical_equivalent(radius_psf):
    # first order in blur / r (r = 8 px): the contour moves by <y^2> / 2r, R^2 / 3 for a pillbox;
    # the numerical equivalent is on a 0.1 px grid (+-0.05 px in R at 0.8: 3.5 %)
    assert float(pillbox_sigma_px(radius_psf)) == pytest.approx(_area_equivalent_sigma(8.0, radius_psf), rel=0.04)


def test_breathing_defocus_from_the_second_generator_is_named_and_fitted(tmp_path):
    rec = tmp_path / "d.mcap"
    # 140 frames (9.3 s, 2.3 periods): sigma -4.2 %, amplitude +10.9 %, period -0.1 %, fall 96.7 %
    # (200 frames: -4.2 %, +9.8 %, -0.03 %, 99.3 %)
    truth = generate(Spec(effects={"defocus": {"radius_px": 1.6, "amplitude_px": 0.8, "period_s": 4.0}}, frames=140,
                          seed=41, width=320, height=240, radius_px=8.0), rec)
    # the catalogue's convention: a pillbox of radius R is sigma_px = R / sqrt(3) (0.924 +- 0.462 px)
    want = truth["catalogue_equivalent"]["defocus"]
    d = diagnose_recording(rec)
    assert d.diagnosis[0] == "defocus", d.verdict_text
    fit = next(e for e in d.effects if e.name == "defocus").params
    assert abs(fit["sigma_px"] / want["sigma_px"] - 1) < 0.2, (fit, want)
    assert abs(fit["amplitude_px"] / want["amplitude_px"] - 1) < 0.2, (fit, want)
    assert abs(fit["period_s"] / 4.0 - 1) < 0.05, fit
    assert heldout_fall(d) >= 0.8, d.heldout


def test_calibration_ends_at_the_blur_that_loses_the_target():
    """A blur at which the baseline's circles are no longer found ends the area-against-blur
    curve (it was an error of the whole diagnosis: matrix row 70, 6.8 px circles, saturated);
    a baseline that is not found without blur is still an error."""
    from types import SimpleNamespace

    from vps_centroid.errors import RecordingError
    from vps_centroid.sim.effects import defocus

    def fc_losing_at(sigma_lost):
        def simulate_replica(seed, fx, n_frames):
            s = fx[0].sigma_px if fx else 0.0
            if s >= sigma_lost:
                raise RecordingError("the target was identified in too few frames (0 of 6)")
            return SimpleNamespace(area=np.full((n_frames, 4), 100.0 - 10.0 * s * s))
        return SimpleNamespace(proxies=[SimpleNamespace(seed=3, shared={})], simulate_replica=simulate_replica)

    sig, area = defocus._calibrate(fc_losing_at(2.0))
    assert sig.tolist() == [0.0, 0.4, 0.8, 1.2, 1.6]
    assert area == pytest.approx(100.0 - 10.0 * sig ** 2)
    with pytest.raises(RecordingError):
        defocus._calibrate(fc_losing_at(0.0))
