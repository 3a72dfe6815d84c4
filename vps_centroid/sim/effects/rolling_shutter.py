"""``rolling_shutter``: see :class:`RollingShutter` (physics, parameters, what it moves). No
``GAP`` yet: the gap diagnosis does not fit it."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, GapModel, check

__all__ = ["RollingShutter", "TIME_CONTINUOUS"]

#: largest line time accepted (s): 1 ms per row, a frame of 480 rows read out in 0.48 s
MAX_LINE_TIME_S = 1e-3

#: built-in motion effects whose ``frame_shifts`` is a function of time once their first
#: draws (a phase) are made, so they can be evaluated at any row's time exactly; a user's
#: effect says so with a class attribute ``time_continuous = True``. Others (random
#: ``vibration``, the ``dropout`` window, which depends on the recording's span) are
#: sampled at the frame times and interpolated linearly between frames.
TIME_CONTINUOUS = ("sync_wobble", "slow_drift")


@dataclass(frozen=True)
class RollingShutter(Effect):
    """A CMOS rolling shutter: row ``j`` is exposed ``j * line_time_s`` after row 0.

    Every whole-frame motion of the image (``sync_wobble``, ``slow_drift``, ``vibration``,
    ``dropout``, a user's motion effect with ``frame_shifts``) is sampled per row at that
    row's own time ``t_n + j * line_time_s`` (``t_n`` = the frame's time = row 0), and each
    row is area-sampled where its shift puts it (the per-scan-line look-ups of
    :class:`~vps_centroid.sim.formation.Formation`, in x and in y). Periodic effects
    (:data:`TIME_CONTINUOUS`) are evaluated at the row times exactly; random ones are
    sampled at the frame times as without the shutter and interpolated linearly between
    frames (the rows of the last frame past its time hold its value). Per-scan-line effects
    (``line_jitter``) are per row already and unchanged. The frame's truth
    (``shift_px``) stays the row-0 value. ``line_time_s = 0`` gives the image without a
    rolling shutter, byte for byte. The scene's own pose motion is not resampled per row
    (poses are per frame).

    Moves: a feature's motion is delayed by ``line_time_s`` times its centre row, so
    features on different rows move with a phase lag ``2 pi f dr line_time_s`` at motion
    frequency ``f`` (their difference is a row-dependent shear); a shift during the frame
    also shears each circle (a small change of its shape).

    Parameters
    ----------
    line_time_s : float
        Time from one row's exposure to the next's (s), in [0, 0.001]; typical CMOS sensors
        10-30 us.
    """

    name: ClassVar[str] = "rolling_shutter"
    stage: ClassVar[str] = "motion"
    line_time_s: float = 20e-6

    def __post_init__(self):
        check("rolling_shutter.line_time_s", self.line_time_s, lo=0.0, hi=MAX_LINE_TIME_S)

    def row_times(self, t_frames_s: np.ndarray, n_rows: int) -> np.ndarray:
        """(F, H) exposure time (s) of every row of every frame."""
        t = np.asarray(t_frames_s, dtype=np.float64)
        return t[:, None] + np.arange(n_rows)[None, :] * float(self.line_time_s)

    def row_shifts(self, motion, t_frames_s: np.ndarray, n_rows: int) -> np.ndarray:
        """(F, H, 2) float64 (dx, dy) px of every row: the sum over ``motion`` (pairs of a
        motion effect with ``frame_shifts`` and a fresh generator of its stream, the one the
        frame-time shifts are drawn from) evaluated at the row times, in the given order."""
        t = np.asarray(t_frames_s, dtype=np.float64)
        tr = self.row_times(t, n_rows)
        total = np.zeros(tr.shape + (2,))
        for e, rng in motion:
            if getattr(e, "time_continuous", e.name in TIME_CONTINUOUS):
                total += e.frame_shifts(tr.reshape(-1), rng).reshape(tr.shape + (2,))
            else:
                fs = e.frame_shifts(t, rng)
                total += np.stack([np.interp(tr, t, fs[:, a]) for a in (0, 1)], axis=-1)
        return total


def _describe(p) -> str:
    lt = float(p["line_time_s"])
    return f"a rolling shutter: each row exposed {lt * 1e6:.3g} us after the one above"


EFFECT = RollingShutter
GAP = GapModel(kind="none", not_fitted="rolling_shutter is not fitted by this version of the gap diagnosis",
               words=_describe)
