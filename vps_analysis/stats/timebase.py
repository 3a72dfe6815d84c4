"""Frame time base from header stamps: nominal frame period, frame slots, gaps.

A recording's frames are not assumed uniform. Each frame is put in a *slot*
``round((t - t0) / period)``; missing slots are dropped frames, kept as NaN in the
regular series so block averages and lags stay in true frame units, never silently
closing a gap.

References
----------
Seed paper section 3.2.2 (images processed "at a rate of about 15 per second").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vps_centroid.errors import ParameterError, RecordingError

__all__ = ["Gap", "TimeBase", "timebase_from_stamps", "regularize", "fill_gaps"]


@dataclass(frozen=True)
class Gap:
    """Frames missing between two received frames.

    Attributes
    ----------
    start_s : float, seconds from the first frame (the last frame before the gap)
    duration_s : float, time between the two frames around the gap
    missing_frames : int
    """

    start_s: float
    duration_s: float
    missing_frames: int


@dataclass(frozen=True)
class TimeBase:
    """Where each received frame sits on a regular frame grid.

    Attributes
    ----------
    stamps_ns : (T,) int64, header stamps in the order used (sorted)
    order : (T,) int64, index into the frames as received that gives ``stamps_ns``
    frame_period_s : float, nominal period (median positive stamp difference)
    slot : (T,) int64, frame slot of each used frame (0 = first frame)
    n_slots : int, slots from first to last frame
    gaps : tuple of Gap
    n_nonmonotonic : int, stamps that went backwards in receive order
    n_duplicates : int, frames dropped because their stamp (slot) repeated
    warnings : tuple of str
    """

    stamps_ns: np.ndarray
    order: np.ndarray
    frame_period_s: float
    slot: np.ndarray
    n_slots: int
    gaps: tuple = ()
    n_nonmonotonic: int = 0
    n_duplicates: int = 0
    warnings: tuple = field(default=())

    def __post_init__(self):
        if not (np.isfinite(self.frame_period_s) and self.frame_period_s > 0):
            raise ParameterError(f"frame_period_s must be > 0, got {self.frame_period_s!r}")

    @property
    def n_frames(self) -> int:
        return int(len(self.slot))

    @property
    def n_dropped(self) -> int:
        return int(self.n_slots - len(self.slot))

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.frame_period_s

    @property
    def t_s(self) -> np.ndarray:
        """(T,) float64, seconds from the first frame."""
        return (self.stamps_ns - self.stamps_ns[0]) * 1e-9

    @property
    def slot_t_s(self) -> np.ndarray:
        """(n_slots,) float64, nominal time of each slot, seconds from the first frame."""
        return np.arange(self.n_slots) * self.frame_period_s

    def to_dict(self) -> dict:
        return {"n_frames": self.n_frames, "n_slots": self.n_slots, "n_dropped": self.n_dropped,
                "frame_period_s": self.frame_period_s, "rate_hz": self.rate_hz,
                "duration_s": float(self.t_s[-1]) if self.n_frames else 0.0,
                "gaps": [g.__dict__ for g in self.gaps], "n_nonmonotonic": self.n_nonmonotonic,
                "n_duplicates": self.n_duplicates, "warnings": list(self.warnings)}


def timebase_from_stamps(stamps_ns, *, frame_period_s: float | None = None,
                         gap_factor: float = 1.5) -> TimeBase:
    """Build the frame grid of a recording from its header stamps.

    Parameters
    ----------
    stamps_ns : (T,) int, header stamps (ns), in the order received
    frame_period_s : float, optional
        Nominal frame period; default: median of the positive stamp differences.
    gap_factor : float
        A difference above ``gap_factor`` periods is a gap.

    Returns
    -------
    TimeBase
        Non-monotonic stamps are sorted (stable) and counted, repeated slots dropped;
        both are reported in ``warnings``.

    Raises
    ------
    RecordingError
        No frames, or stamps that do not advance at all.
    """
    st = np.asarray(stamps_ns, dtype=np.int64).ravel()
    if st.size == 0:
        raise RecordingError("no frames: the recording holds no stamped messages to analyse")
    warnings = []
    back = int(np.count_nonzero(np.diff(st) < 0))
    order = np.argsort(st, kind="stable")
    s = st[order]
    if back:
        warnings.append(f"{back} stamp(s) went backwards; frames were re-ordered by header stamp")
    d = np.diff(s)
    pos = d[d > 0]
    if frame_period_s is None:
        if pos.size == 0:
            if s.size == 1:
                frame_period_s = 1.0 / 15.0
                warnings.append("a single frame: frame period unknown, assumed 1/15 s")
            else:
                raise RecordingError(f"all {s.size} frames carry the same stamp {int(s[0])} ns: "
                                     "no time base")
        else:
            frame_period_s = float(np.median(pos)) * 1e-9
    elif not frame_period_s > 0:
        raise ParameterError(f"frame_period_s must be > 0, got {frame_period_s!r}")
    slot = np.rint((s - s[0]) * 1e-9 / frame_period_s).astype(np.int64)
    keep = np.ones(s.size, bool)
    keep[1:] = np.diff(slot) > 0
    n_dup = int(np.count_nonzero(~keep))
    if n_dup:
        warnings.append(f"{n_dup} frame(s) fell on an already used frame slot (duplicate or "
                        "too-close stamps) and were dropped")
    s, slot, order = s[keep], slot[keep], order[keep]
    gaps = []
    ds = np.diff(slot)
    for k in np.flatnonzero(ds > 1):
        dt = (s[k + 1] - s[k]) * 1e-9
        if dt > gap_factor * frame_period_s:
            gaps.append(Gap(float((s[k] - s[0]) * 1e-9), float(dt), int(ds[k] - 1)))
    if gaps:
        miss = sum(g.missing_frames for g in gaps)
        warnings.append(f"{miss} dropped frame(s) in {len(gaps)} gap(s) detected from stamps; "
                        "kept as missing slots, not closed up")
    return TimeBase(s, order, float(frame_period_s), slot, int(slot[-1]) + 1, tuple(gaps),
                    back, n_dup, tuple(warnings))


def regularize(values, tb: TimeBase) -> np.ndarray:
    """Put per-frame values on the regular frame grid, NaN in dropped slots.

    Parameters
    ----------
    values : (T_received, ...) array, in received order (as the stamps given to
        :func:`timebase_from_stamps`)
    tb : TimeBase

    Returns
    -------
    (n_slots, ...) float64
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.full((tb.n_slots,) + v.shape[1:], np.nan)
    out[tb.slot] = v[tb.order]
    return out


def fill_gaps(series) -> tuple[np.ndarray, int]:
    """Linear interpolation over NaN slots of a 1-D series (ends held).

    Returns the filled (N,) float64 series and how many values were filled.
    Used only where a method needs a gap-free series (Allan deviation, Ljung-Box,
    periodogram); the count is reported beside those results.
    """
    x = np.asarray(series, dtype=np.float64)
    bad = ~np.isfinite(x)
    n = int(np.count_nonzero(bad))
    if n == 0:
        return x, 0
    good = np.flatnonzero(~bad)
    if good.size == 0:
        raise ParameterError("series has no finite value")
    y = x.copy()
    y[bad] = np.interp(np.flatnonzero(bad), good, x[good])
    return y, n
