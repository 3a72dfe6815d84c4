"""``gain``: see :class:`Gain` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, GapModel, LineContext, check

__all__ = ['Gain']


@dataclass(frozen=True)
class Gain(Effect):
    """Video signal amplitude (section 3.2.3.2): the whole signal scaled by
    ``amplitude_vpp / nominal_vpp`` (1.5 V is full scale, see the module docstring).

    Moves: the gray levels and the contrast (so gray noise matters relatively more); the
    centroids barely (the paper: < 0.004 px from 1.5 down to 0.6 Vpp), since the threshold
    sits midway between the measured levels. Measured on ``camera_sync``: 0.6 Vpp raises
    std x by 0.0014 px and std y by 0.0024 px.

    Parameters
    ----------
    amplitude_vpp : float
        Signal amplitude (V peak-to-peak), > 0.
    nominal_vpp : float
        The camera's own amplitude (1.5 V in the paper), > 0.
    """

    name: ClassVar[str] = "gain"
    stage: ClassVar[str] = "signal"
    amplitude_vpp: float = 1.5
    nominal_vpp: float = 1.5

    def __post_init__(self):
        check("gain.amplitude_vpp", self.amplitude_vpp, lo=0.0, lo_open=True)
        check("gain.nominal_vpp", self.nominal_vpp, lo=0.0, lo_open=True)

    def apply_signal(self, volts: np.ndarray, ctx: "LineContext", rng: np.random.Generator) -> np.ndarray:
        return volts * (self.amplitude_vpp / self.nominal_vpp)


EFFECT = Gain
GAP = GapModel(kind="none",
               not_fitted="not identifiable: the baseline uses the measured plate and circle levels, and a gain only "
                          "rescales them; it would need the camera's nominal levels")
