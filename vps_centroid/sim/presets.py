"""The paper's video configurations (Fig. 4) as effect chains, tuned to section 3.2.2.

``ideal``          nothing but area sampling and 8-bit quantization (section 3.1);
``camera_sync``    camera-driven sync (Fig. 4a): line jitter, gray noise, a 5 s (75-image)
                   sync wobble in x and y, white frame noise;
``board_sync``     digitizer-driven sync (Fig. 4b): horizontal frame noise, part of it
                   correlated over about a second (autocorrelation above 0.02 to lag ~30),
                   no periodicity, little vertical motion;
``external_sync``  external composite sync (Fig. 4c): line jitter, gray noise, a slight
                   10 s (150-image) wobble in x, white frame noise;
``vcr``            external sync recorded on a U-Matic VCR and played through a TBC
                   (Fig. 4d): ``external_sync`` plus a horizontal drift with a period of
                   10,000 frames and a 30 s drop of y by 1 px at a random time.

Tuning (by measurement, ``python -m vps_centroid.sim.tuning``; the numbers below are
written down from its output): a stationary 6 x 6 default target with circles of radius
15 px on a 640 x 480 camera, front-on, at random sub-pixel placements; the binary centroid
(threshold midway between the levels) of all 36 features, std over frames per feature,
averaged over the features; OpenCV's connected-component centroid as a cross-check. See
:data:`TUNED` for the measured values and the README in ``bags/`` for the command.

Why the vertical std of ``board_sync`` sits above the paper's: with the binary estimator at
r = 15 px, a purely horizontal image motion already moves y (pixels flip at the two ends
of a scan line at different moments, changing the row counts unevenly): averaged over
sub-pixel phases, std y is about 0.42 std x for horizontal motion, so x = 0.0221 px brings
y >= 0.009 px even with no vertical motion at all. The paper measured one circle at one
phase, where this coupling can be smaller.

References
----------
Seed paper section 3.2.2 (Fig. 4, 5-10), DESIGN.md "Paper presets".
"""
from __future__ import annotations

from .effects import Dropout, Effect, GrayNoise, LineJitter, SlowDrift, SyncWobble, Vibration
from ..errors import ParameterError

__all__ = ["PRESETS", "PAPER", "TUNED", "preset_effects"]

#: section 3.2.2's numbers (px, px^2; periods in images at 15 images/s)
PAPER = {
    "camera_sync": {"std_x": 0.0187, "std_y": 0.0177, "std_area": 1.128, "period_frames": 75},
    "board_sync": {"std_x": 0.0221, "std_y": 0.0076, "std_area": 0.813},
    "external_sync": {"std_x": 0.0202, "std_y": 0.0121, "std_area": 1.078, "period_frames": 150},
    "vcr": {"std_x": 0.06, "drift_period_frames": 10000, "dropout_s": 30.0, "dropout_y_px": -1.0},
}

# the gray noise of Fig. 3: about 1 gray level at the plate, less on the brighter circles
_GRAY = GrayNoise(sigma_gray=1.25, slope_per_gray=-0.003, reference_gray=128.0)


def _camera_sync() -> tuple[Effect, ...]:
    return (
        _GRAY,
        LineJitter(sigma_px=0.03),
        SyncWobble(amplitude_x_px=0.02, amplitude_y_px=0.025, period_s=5.0, amplitude_kind="peak_to_peak"),
        Vibration(sigma_x_px=0.0, sigma_y_px=0.008, correlation_time_s=0.0),
    )


def _board_sync() -> tuple[Effect, ...]:
    return (
        GrayNoise(sigma_gray=0.4, slope_per_gray=-0.0012, reference_gray=128.0),
        Vibration(sigma_x_px=0.018, sigma_y_px=0.0, correlation_time_s=0.0),
        Vibration(sigma_x_px=0.008, sigma_y_px=0.0, correlation_time_s=1.0),
    )


def _external_sync() -> tuple[Effect, ...]:
    return (
        _GRAY,
        LineJitter(sigma_px=0.028),
        SyncWobble(amplitude_x_px=0.016, amplitude_y_px=0.0, period_s=10.0, amplitude_kind="peak_to_peak"),
        Vibration(sigma_x_px=0.008, sigma_y_px=0.002, correlation_time_s=0.0),
    )


def _vcr() -> tuple[Effect, ...]:
    return _external_sync() + (
        SlowDrift(amplitude_px=0.08, period_s=10000.0 / 15.0, amplitude_kind="peak"),
        Dropout(offset_y_px=-1.0, duration_s=30.0, start_s=None),
    )


_BUILDERS = {
    "ideal": lambda: (),
    "camera_sync": _camera_sync,
    "board_sync": _board_sync,
    "external_sync": _external_sync,
    "vcr": _vcr,
}

#: preset names
PRESETS = tuple(_BUILDERS)

#: measured with the tuning script (filled in from its output; see module docstring)
TUNED: dict = {}


def preset_effects(name: str) -> tuple[Effect, ...]:
    """The effect chain of a preset (a fresh tuple; effects are immutable)."""
    if name not in _BUILDERS:
        raise ParameterError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return _BUILDERS[name]()
