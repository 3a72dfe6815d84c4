"""The effects of today's cameras in the simulator, against their definitions."""
import math

import cv2
import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.sim import Scene, Simulator, make_effect


def _scene(**kw):
    return Scene.stationary(radius_px=8.0, width=160, height=120, **kw)


def _frames(effects, n=4, seed=3, **kw):
    return [f.image for f in Simulator(_scene(**kw), effects, seed=seed).run(n)]


def test_flicker_is_a_frame_gain_on_plate_and_circles():
    fl = make_effect("illumination_flicker", depth=0.1, beat_hz=1.25, phase_rad=0.0)   # 15 fps: 1/12 cycle a frame
    ref = Simulator(_scene(dtype=np.uint16), [make_effect("gain")], seed=1).run(4)
    got = Simulator(_scene(dtype=np.uint16), [fl], seed=1).run(4)
    for n, (a, b) in enumerate(zip(ref, got)):
        g = 1 + 0.1 * math.sin(2 * math.pi * 1.25 * n / 15.0)
        a, b = a.image.astype(float), b.image.astype(float)
        # 16-bit quantization: within half a unit of the scaled reference (plus its own rounding)
        assert np.max(np.abs(b - g * a)) <= 0.5 + 0.5 * g + 1e-9


def test_compression_is_opencv_jpeg_of_the_quantized_frame():
    clean = _frames([make_effect("gray_noise", sigma_gray=1.0)])
    jp = _frames([make_effect("gray_noise", sigma_gray=1.0), make_effect("compression", quality=30)])
    for a, b in zip(clean, jp):
        ok, buf = cv2.imencode(".jpg", a, [cv2.IMWRITE_JPEG_QUALITY, 30])
        assert np.array_equal(cv2.imdecode(buf, cv2.IMREAD_UNCHANGED), b)
        assert not np.array_equal(a, b)
    with pytest.raises(ParameterError, match="compression.quality must be a whole number"):
        make_effect("compression", quality=50.5)
    with pytest.raises(ParameterError, match="compression.quality must be <= 100"):
        make_effect("compression", quality=101)
    with pytest.raises(ParameterError, match="8-bit"):
        _frames([make_effect("compression")], n=1, dtype=np.uint16)


def test_defocus_blur_follows_its_sine():
    d = make_effect("defocus", sigma_px=1.0, amplitude_px=0.8, period_s=16 / 15.0, phase_rad=0.0)
    imgs = _frames([d], n=9, dtype=np.uint16)
    # edge steepness: the largest horizontal gradient falls as the blur grows
    steep = [float(np.max(np.abs(np.diff(i.astype(float), axis=1)))) for i in imgs]
    sig = [d.sigma_at(n / 15.0, 0.0) for n in range(9)]
    assert np.argmax(sig) == 4 and np.argmin(steep) == 4
    assert np.corrcoef(sig, steep)[0, 1] < -0.95
    with pytest.raises(ParameterError, match="defocus.period_s must be > 0"):
        make_effect("defocus", period_s=0)
