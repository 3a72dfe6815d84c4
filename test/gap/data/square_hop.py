"""A user's own effect, outside the package: the whole image hops between two rest positions
in y (a loose camera mount clicking to and fro), a square wave of ``period_s``.

Loaded by ``vps_centroid.sim.effects.load_effect_file`` (or ``VPS_EFFECTS_PATH``); the README's
worked example is this file.
"""
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from vps_centroid.sim.effects import Effect, FitPlan, GapModel, check


@dataclass(frozen=True)
class SquareHop(Effect):
    """The image is ``+amplitude_y_px`` for half of each period and ``-amplitude_y_px`` for the
    other half (random phase). Moves: the y common mode (std, Allan deviation, spectrum).

    Parameters
    ----------
    amplitude_y_px : float
        Half the hop (px), >= 0.
    period_s : float
        Period (s), > 0.
    """

    name: ClassVar[str] = "square_hop"
    stage: ClassVar[str] = "motion"          # a whole-frame shift during image formation
    amplitude_y_px: float = 0.03
    period_s: float = 4.0

    def __post_init__(self):
        check("square_hop.amplitude_y_px", self.amplitude_y_px, lo=0.0)
        check("square_hop.period_s", self.period_s, lo=0.0, lo_open=True)

    @property
    def max_shift_px(self) -> float:
        return self.amplitude_y_px

    def frame_shifts(self, t_s, rng):
        """(F, 2) px (dx, dy) at frame times ``t_s`` (s)."""
        phase = rng.uniform()
        up = ((np.asarray(t_s, dtype=np.float64) / self.period_s + phase) % 1.0) < 0.5
        dy = np.where(up, self.amplitude_y_px, -self.amplitude_y_px)
        return np.stack([np.zeros_like(dy), dy], axis=1)


def _fit(fc):
    """Period from a sine search of the y common mode (a square wave's fundamental), fixed;
    the amplitude (pi / 4 of the fundamental's) by a bounded search of its log."""
    periods = np.geomspace(4.0 / fc.fps, fc.duration_s / 2, 300)
    period, a1, _ = fc.sine_fit(fc.t, fc.cm[:, 1], periods, fc.blk)
    a0 = math.log(max(a1 * math.pi / 4, 1e-4))

    def unpack(v):
        return {"amplitude_y_px": float(math.exp(v[0])), "period_s": float(period)}
    return FitPlan(np.array([a0]), unpack, method="bounded", bounds=(a0 - math.log(3), a0 + math.log(3)),
                   options={"xatol": 0.01, "maxiter": 25})


EFFECT = SquareHop
GAP = GapModel(kind="centroid", stats=("cm_std_y", "adev_y", "psd_y", "std_y"), split="time", fit=_fit,
               words=lambda p: f"the image hops by +-{p['amplitude_y_px']:.3g} px in y every {p['period_s']:.3g} s")
