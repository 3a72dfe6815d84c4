"""The paper's video configurations (Fig. 4) as effect chains, tuned to section 3.2.2.

``ideal``          nothing but area sampling and 8-bit quantization (section 3.1);
``camera_sync``    camera-driven sync (Fig. 4a): line jitter, gray noise, a 5 s (75-image)
                   sync wobble in x and y, white frame noise;
``board_sync``     digitizer-driven sync (Fig. 4b): horizontal frame noise, part of it
                   correlated over about a second (autocorrelation above 0.02 to lag ~30),
                   no periodicity, no vertical motion, little gray noise;
``external_sync``  external composite sync (Fig. 4c): line jitter, gray noise, a slight
                   10 s (150-image) wobble in x, white frame noise;
``vcr``            external sync recorded on a U-Matic VCR and played through a TBC
                   (Fig. 4d): ``external_sync`` plus the TBC's residual horizontal timing
                   noise, a horizontal drift with a period of 10,000 frames and a 30 s drop
                   of y by 1 px at a random time (both with random phase: they differed
                   between playbacks of one tape).

Tuning (by measurement): a stationary 6 x 6 default target with circles of radius 15 px
on a 640 x 480 camera, front-on, at 4 random sub-pixel placements (each feature of a
placement has its own sub-pixel phase), 1000 frames each; the binary centroid (threshold
midway between the levels) of all 36 features, std over frames per feature, averaged over
the features; OpenCV's thresholded connected-component centroid as a cross-check (it gives
the same numbers to 3 digits). Command and result (written down in :data:`TUNED`)::

    python -m vps_centroid.sim.tuning --frames 1000 --placements 4

    preset         std x [min-max over placements]  std y                    std area             M=32 cut x/y  period x
    camera_sync    0.0195 [0.0183-0.0206] (0.0187)  0.0172 [0.0163-0.0181] (0.0177)  1.041 [0.999-1.074] (1.128)  0.68 / 0.60  75
    board_sync     0.0214 [0.0190-0.0246] (0.0221)  0.0095 [0.0091-0.0100] (0.0076)  0.732 [0.686-0.801] (0.813)  0.61 / 0.67  none
    external_sync  0.0200 [0.0185-0.0211] (0.0202)  0.0130 [0.0127-0.0132] (0.0121)  1.038 [1.002-1.069] (1.078)  0.69 / 0.80  151

(paper values in parentheses). ``board_sync``'s autocorrelation of x (3000 frames, mean over
features) is 0.20 at lag 1, 0.09 at 20, 0.029 at 30, then within eq. (2)'s 95 % band.
``vcr`` over 25,000 frames (:func:`vps_centroid.sim.tuning.vcr_study`): std x 0.064 px,
drift period 10,000 frames from 25-frame block averages, a 30 s drop of y by 1.00 px,
autocorrelation of x >= 0.34 at every lag up to 500, M = 32 cuts std x by 39 %.

Section 3.2.4 from the simulator alone (:func:`vps_centroid.sim.tuning.radius_study`,
``camera_sync``, a 2 x 2 target, radii 28-84 px, 300 frames x 2 placements): std x falls
from 0.0149 to 0.0104 px, std y from 0.0137 to 0.0126 px; log-log slopes -0.31 (x) and
-0.10 (y). Why: the per-line parts (line jitter, and the gray noise on the edges) average
over the ~2r scan lines and ~2 pi r edge pixels of a circle, so they fall as r^-1/2; the
whole-frame parts (sync wobble, vibration) move every line alike and do not fall with r.
x is a mix of both, so its slope lies between -1/2 and 0; y is almost all whole-frame
motion, so it barely falls, as Fig. 11 shows.

board_sync's std y (0.0095 against 0.0076, +25 %) is the one miss, and it is the binary
estimator's, not the chain's: purely horizontal whole-frame motion already moves the binary
y by about 0.42 of x at r = 15 px (mean over 4 placements x 36 phases; a pixel centre that
crosses the thresholded contour at angle theta moves the centroid by (cos, sin) theta, and
only pairs mirrored about the centre row cancel), so x = 0.022 px forces y of about 0.009.
What was measured against it (``python -m vps_centroid.sim.tuning --coupling`` and
``--blur-px``, same placements and draws at every setting)::

    horizontal-only vibration 0.022 px, y/x:   sharp 0.42 | optical blur sigma 0.3 px 0.40,
        0.5 px 0.38, 0.7 px 0.36, 1.0 px 0.35, 1.5 px 0.38 (sharp circles of r = 14.9-15.3 px
        give 0.36-0.40: blur moves the ratio about as much as a tenth of a pixel of radius)
    board_sync, 1000 frames x 4 placements:  sharp x 0.0214 y 0.0095 area 0.732 |
        blur 0.5 px: 0.0217 / 0.0090 / 0.763 | 0.7 px: 0.0222 / 0.0090 / 0.766 |
        1.0 px: 0.0230 / 0.0095 / 0.830
    blur 0.7 px on the others:  camera_sync 0.0201 / 0.0187 / 1.123 (all within 8 %),
        external_sync 0.0206 / 0.0146 (+21 %) / 1.123
    interlace (even and odd fields shifted independently, 0.022 px each): y/x 0.52
    distribution of the whole-frame x shift at std 0.022: Gaussian 0.42, Laplace 0.40,
        sparse (25 % of frames moved, std 0.044) 0.35; larger motion, std 0.04 / 0.06: 0.32 / 0.26

Optical blur (:class:`vps_centroid.sim.scene.Scene` ``blur_sigma_px``, a Gaussian PSF on
the irradiance before the pixels sample it) leaves the 50 % contour of a circle a circle,
so the lattice coupling stays; with the digitizer noise it spreads edge noise over more
pixels, which adds isotropic noise (external_sync's y rises). It is therefore *not* part of
the presets (they stay sharp and bit-identical to the recordings in ``bags/``). Interlace
makes the coupling worse. What does explain the paper's number: it is one circle at one
sub-pixel phase (section 3.2.2 measured "a stationary target circle"), and the ratio is a
property of the phase: over single circles of ``board_sync`` std y runs from 0.0036
(10th percentile) through 0.0087 (median) to 0.0155 (90th), and half of them are within
15 % of, or below, 0.0076.

Why no retuning reaches all three of board_sync's numbers as feature means (session 2, 4
placements x 1000-3000 frames, same measurement): every binary-centroid change is pixel
centres crossing the thresholded contour, and the paper's triple needs x / y = 2.9 and
area / y = 107 px^2/px at once. Measured ratios (x / y, area / y)::

    whole-frame horizontal motion, Gaussian (the preset)         2.25   77
    per-line jitter (0.03 / 0.06 px)                             1.51 / 1.60   82 / 81
    gray noise alone                                             1.25   81
    bursty motion (active 10-25 % of the time, bursts 0.1-2 s)   2.3-2.7   76-78
      + a frame-common gray offset of 0.3-1.2 levels             2.4-2.6   81-88
      + optical blur 1 px                                        2.4-2.6   84-87
      + optical blur 0.7-1 px and a 0.6-level frame offset       2.2-2.4   97-106
    board_sync + lowpass 2 MHz along the lines                   2.45-2.70   74-78

Large coherent shifts raise x / y (x adds linearly over crossings, y only as their square
root) but take area with them; only a radial change (a level offset, blur) raises area / y,
and it raises y too. The best (optical blur 1 px + motion active 12 % of the time in 2 s
bursts) gives 0.0205 / 0.0084 / 0.710, i.e. -7 % / +11 % / -13 %: inside 15 % only at the
edges, by two mechanisms chosen for the number rather than the chain, so it is not adopted.

References
----------
Seed paper section 3.2.2 (Fig. 4, 5-10), DESIGN.md "Paper presets".
"""
from __future__ import annotations

from ..errors import ParameterError
from .effects import Dropout, Effect, GrayNoise, LineJitter, SlowDrift, SyncWobble, Vibration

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
        GrayNoise(sigma_gray=0.3, slope_per_gray=-0.001, reference_gray=128.0),
        Vibration(sigma_x_px=0.0165, sigma_y_px=0.0, correlation_time_s=0.0),
        Vibration(sigma_x_px=0.0105, sigma_y_px=0.0, correlation_time_s=1.2),
    )


def _external_sync() -> tuple[Effect, ...]:
    return (
        _GRAY,
        LineJitter(sigma_px=0.033),
        SyncWobble(amplitude_x_px=0.016, amplitude_y_px=0.0, period_s=10.0, amplitude_kind="peak_to_peak"),
        Vibration(sigma_x_px=0.004, sigma_y_px=0.0, correlation_time_s=0.0),
    )


def _vcr() -> tuple[Effect, ...]:
    return _external_sync() + (
        # the time-base corrector's residual timing error: horizontal, frame to frame
        Vibration(sigma_x_px=0.045, sigma_y_px=0.0, correlation_time_s=0.0),
        SlowDrift(amplitude_px=0.05, period_s=10000.0 / 15.0, amplitude_kind="peak"),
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

#: measured with the tuning script (module docstring): mean over 4 placements x 36 features
TUNED: dict = {
    "camera_sync": {"std_x": 0.0195, "std_y": 0.0172, "std_area": 1.041, "period_frames": 75},
    "board_sync": {"std_x": 0.0214, "std_y": 0.0095, "std_area": 0.732},
    "external_sync": {"std_x": 0.0200, "std_y": 0.0130, "std_area": 1.038, "period_frames": 151},
    "vcr": {"std_x": 0.064, "drift_period_frames": 10000, "dropout_s": 30.0, "dropout_y_px": -1.00},
}


def preset_effects(name: str) -> tuple[Effect, ...]:
    """The effect chain of a preset (a fresh tuple; effects are immutable)."""
    if name not in _BUILDERS:
        raise ParameterError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return _BUILDERS[name]()
