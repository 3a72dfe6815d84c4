"""``dropout``: see :class:`Dropout` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, FitPlan, GapModel, check

__all__ = ['Dropout']


@dataclass(frozen=True)
class Dropout(Effect):
    """An interval where the image drops vertically (VCR/TBC, section 3.2.2.4).

    From ``start_s`` for ``duration_s`` the whole frame is moved by ``offset_y_px`` (the
    paper: about 30 s, y about 1.0 px below its average; negative = up the image, smaller
    y). ``start_s`` None: uniform over the recording (it differed between playbacks).

    Moves: mean and std of y over any run containing the interval (a step, not noise);
    nothing in x.

    Parameters
    ----------
    offset_y_px : float
        Shift of y during the interval (px).
    duration_s : float
        Length of the interval (s), > 0.
    start_s : float or None
        Start (s from the first frame), >= 0; None: random within the recording.
    """

    name: ClassVar[str] = "dropout"
    stage: ClassVar[str] = "motion"
    offset_y_px: float = -1.0
    duration_s: float = 30.0
    start_s: float | None = None

    def __post_init__(self):
        check("dropout.offset_y_px", self.offset_y_px)
        check("dropout.duration_s", self.duration_s, lo=0.0, lo_open=True)
        check("dropout.start_s", self.start_s, lo=0.0, allow_none=True)

    @property
    def max_shift_px(self) -> float:
        return abs(self.offset_y_px)

    def window(self, t_s: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
        """(start, end) s of the drop for a recording with frame times ``t_s``."""
        t = np.asarray(t_s, dtype=np.float64)
        u = rng.uniform()
        if self.start_s is not None:
            s = float(self.start_s)
        else:
            t0, t1 = (float(t[0]), float(t[-1])) if t.size else (0.0, 0.0)
            s = t0 + u * max(t1 - t0 - self.duration_s, 0.0)
        return s, s + self.duration_s

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        s, e = self.window(t, rng)
        dy = np.where((t >= s) & (t < e), self.offset_y_px, 0.0)
        return np.stack([np.zeros_like(dy), dy], axis=1)


# -- gap diagnosis ------------------------------------------------------------------------
#: a step is a dropout only when its offset stands this many standard errors out of the noise
STEP_SIGNIFICANCE = 6.0


def _offset(v, blk, i0, j0):
    """The step's offset over frames [i0, j0) of ``v``, least squares beside one offset per
    time block: the common mode lost each block's mean, and a block the step fills most of
    lost most of the step with it (the plain inside-minus-outside mean read -0.020 px of a
    -0.030 px step filling half of one 10 s block; -0.030 with the block offsets)."""
    ind = np.zeros(v.size)
    ind[i0:j0] = 1.0
    A = np.concatenate([ind[:, None], blk], 1)
    c, *_ = np.linalg.lstsq(A, v, rcond=None)
    return float(c[0])


def _fit(fc):
    """Start and duration of the largest step of the y common mode (direct estimate, on the
    common mode of the whole recording as one block), its
    offset by least squares beside the time blocks' offsets (:func:`_offset`); all three
    fixed (not refined on the gap: see below)."""
    step = max(2, int(round(0.5 * fc.fps)))
    whole = getattr(fc, "cm_whole", None)
    cm = fc.cm_all if whole is None else whole
    i0, j0, off = fc.interval(fc.t_all, cm[:, 1], step)
    blk = getattr(fc, "blk_all", None)
    if blk is not None and j0 > i0:
        off = _offset(fc.cm_all[:, 1], blk, i0, j0)
    start, dur = float(fc.t_s[i0]), float((j0 - i0) / fc.fps)
    note = ""
    # the x common mode over the same interval: a dropout moves only y
    i0x, j0x, offx = fc.interval(fc.t_all, cm[:, 0], step)
    if blk is not None and j0x > i0x:
        offx = _offset(fc.cm_all[:, 0], blk, i0x, j0x)
    if abs(offx) > 0.5 * abs(off) and abs(i0x - i0) < 3 * step:
        note = "the step is in x as well as y: a camera sag or bump (confounder), not a TBC dropout"
    sig_cm = math.exp(fc.base_stat_all("cm_std_y"))
    n = fc.n_frames
    k_in = j0 - i0
    zstep = abs(off) * math.sqrt(k_in * (n - k_in) / n) / max(sig_cm, 1e-9)
    if zstep < STEP_SIGNIFICANCE:
        note = f"no significant step (offset {off:.3g} px is {zstep:.1f} standard errors)"
    elif j0 >= n - step or i0 <= step:
        note = ("the step does not come back within the recording: a shift (camera sag, bumped target) "
                "rather than a dropout")

    def unpack(v):
        return {"offset_y_px": float(v[0]), "start_s": start, "duration_s": max(dur, 1.0 / fc.fps)}
    # the offset is the direct estimate, not refined on the gap: its standard error
    # (sig_cm sqrt(n / (k (n - k))), 0.0003 px on 300 frames) is far below what the gap's
    # std-like statistics resolve, and those trade a step's size against the noise level: on
    # the second generator's recordings, whose common-mode noise is below the baseline's
    # (0.1-0.3x its power at 0.13-0.22 s), the gap's minimum sat 15-27 % short of the step
    return FitPlan(np.array([off]), unpack, method="none", note=note)


def _words(p):
    f = "{:.3g}".format
    return (f"a dropout: the image moves {f(p['offset_y_px'])} px in y from {f(p['start_s'])} s "
            f"for {f(p['duration_s'])} s")


EFFECT = Dropout
#: held out by features: one event, no time block repeats it
GAP = GapModel(kind="centroid", stats=("step_y", "cm_std_y", "adev_y", "psd_y", "std_y"), split="features",
               fit=_fit, words=_words)
