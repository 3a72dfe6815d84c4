"""The effect catalogue: every hardware effect of the seed paper as a small physical model.

Each effect is a frozen dataclass whose fields carry units, validated on construction
(the error names the field and quotes the value). Effects act where they physically act,
in one of five stages of the video chain, applied in this order by
:class:`vps_centroid.sim.simulator.Simulator`:

1. ``lens``   - the true lens: extra distortion the published camera model lacks
   (``lens_distortion``), a focal length growing during warm-up (``scale_drift``, each frame
   formed through its own camera); changes the formed image, not the CameraInfo.
2. ``motion`` - the image moves during formation: per scan line (``line_jitter``) or the
   whole frame (``sync_wobble``, ``slow_drift``, ``dropout``, ``vibration``). The shifts go
   into the summed-area look-ups of :class:`~vps_centroid.sim.formation.Formation`, so a
   shifted line is area-sampled where it lands; nothing perturbs centroids afterwards.
   ``rolling_shutter`` samples the whole-frame motion per row, at row ``j``'s exposure time
   ``t + j * line_time_s`` (per-row dx and dy in the same look-ups).
3. ``signal`` - the analog video line in volts: ``gain``, then ``coherent_noise`` added
   along the line at each pixel's time, then ``lowpass`` filtering along the line (the
   cable).
4. ``digitizer`` - ``gray_noise`` added in gray levels.
5. quantization to the output type (always on; section 3.1 is image formation itself).
6. ``image``   - the quantized frame as delivered: ``compression`` (JPEG through a
   compressed image transport).

Volts-to-gray mapping
---------------------
The paper's camera gives 1.5 V peak-to-peak (section 3.2.3.1). Here the video signal above
black, ``v`` (V), maps to 8-bit gray ``g = 255 * v / 1.5 V`` at nominal gain: 1.5 V is full
scale, 1 gray level = 5.88 mV. So ``coherent_noise`` of 15 mV is 2.55 gray levels and of
150 mV is 25.5; ``gain`` of 0.6 Vpp scales the whole signal (plate and circles) by 0.6 / 1.5.
For uint16 output the same 8-bit-scale values are scaled to the bit depth at quantization.

Video timing (RS-170, the paper's cameras): line period 63.556 us, active line 52.656 us
across the image width, 2:1 interlace (even rows in the first field, odd rows 1/59.94 s
later). Pixel ``(i, j)`` of a frame starting at ``t`` is on the line at
``t + (i % 2) * 262.5 * T_line + (i // 2) * T_line + j * T_active / W``.

Randomness
----------
Every stochastic effect takes its own :class:`numpy.random.Generator` and draws *standard*
variates (unit normals, uniforms) that its parameters then scale. The simulator gives each
effect a generator derived from (seed, effect name, occurrence), so the same seed gives the
same draws whatever the other effects or the parameter values: common random numbers.

References
----------
Seed paper sections 2, 3.2.1-3.2.3; R. K. Lenz and R. Y. Tsai, IEEE PAMI 10(5), 1988
(line jitter); EIA RS-170 (video timing).

One module per effect
---------------------
Each effect lives in its own module of this package (``line_jitter.py``, ``sync_wobble.py``,
...), which holds everything about it: the class (its physics, where in the chain it acts,
its parameters with units in their names, their ranges and the errors on bad values, the
statistics it moves) and ``GAP``, its model in the gap diagnosis
(:class:`~vps_centroid.sim.effects._base.GapModel`: the statistics screened, the fast proxy,
the fit's initial guess / bounds / identifiable parameters, the held-out split). The
registry :data:`REGISTRY` (and the older ``EFFECTS``, name -> class) is filled from these
modules; the simulator, ``vps_analysis simulate --effect``, ``vps_analysis effects``,
synthetic_camera and ``vps_analysis gap`` all iterate over it. A user adds an effect of their
own with :func:`register` or :func:`load_effect_file` (a Python file defining ``EFFECT`` and,
optionally, ``GAP``), or by naming such files in ``VPS_EFFECTS_PATH`` (``:``-separated).
"""
from __future__ import annotations

import importlib
import importlib.util
import os
from dataclasses import fields
from pathlib import Path

from ...errors import ParameterError
from ._base import VOLTS_FULL_SCALE, Effect, FitPlan, GapModel, LineContext, VideoTiming, check, gray_to_volts, volts_to_gray
from .coherent_noise import WAVEFORMS, CoherentNoise
from .compression import Compression
from .defocus import Defocus
from .dropout import Dropout
from .gain import Gain
from .gray_noise import GrayNoise
from .illumination_flicker import IlluminationFlicker
from .lens_distortion import LensDistortion
from .line_jitter import LineJitter
from .lowpass import Lowpass
from .rolling_shutter import RollingShutter
from .scale_drift import ScaleDrift
from .slow_drift import SlowDrift
from .sync_wobble import SyncWobble
from .vibration import Vibration

__all__ = [
    "EFFECTS", "REGISTRY", "Effect", "GapModel", "FitPlan", "VideoTiming", "VOLTS_FULL_SCALE", "gray_to_volts",
    "volts_to_gray", "GrayNoise", "LineJitter", "SyncWobble", "SlowDrift", "Dropout", "Vibration", "Lowpass",
    "Gain", "CoherentNoise", "LensDistortion", "IlluminationFlicker", "Defocus", "Compression",
    "ScaleDrift", "RollingShutter",
    "WAVEFORMS", "LineContext", "make_effect", "parse_effect",
    "register", "unregister", "load_effect_file", "gap_model", "check",
]

#: the built-in effect modules, in catalogue order (names fixed by DESIGN.md)
BUILTIN_MODULES = ("gray_noise", "line_jitter", "sync_wobble", "slow_drift", "dropout", "vibration", "lowpass",
                   "gain", "coherent_noise", "lens_distortion", "illumination_flicker", "defocus", "compression",
                   "scale_drift", "rolling_shutter")

#: catalogue name -> class
EFFECTS: dict[str, type] = {}
#: catalogue name -> its GapModel (None: the gap diagnosis does not know it)
REGISTRY: dict[str, GapModel | None] = {}


def register(cls: type, gap: GapModel | None = None, *, replace: bool = False) -> type:
    """Add an effect class (a frozen dataclass subclass of :class:`Effect` with ``name`` and
    ``stage``) and its gap model to the catalogue; returns the class."""
    if not (isinstance(cls, type) and issubclass(cls, Effect)):
        raise ParameterError(f"an effect must be a subclass of Effect, got {cls!r}")
    name = getattr(cls, "name", "")
    if not name or not name.isidentifier():
        raise ParameterError(f"effect class {cls.__name__} needs a name (an identifier), got {name!r}")
    if cls.stage not in ("lens", "motion", "signal", "digitizer", "image"):
        raise ParameterError(f"effect {name}: stage must be lens, motion, signal, digitizer or image, "
                             f"got {cls.stage!r}")
    if name in EFFECTS and EFFECTS[name] is not cls and not replace:
        raise ParameterError(f"effect {name!r} is already in the catalogue")
    if gap is not None and not isinstance(gap, GapModel):
        raise ParameterError(f"effect {name}: GAP must be a GapModel, got {gap!r}")
    EFFECTS[name] = cls
    REGISTRY[name] = gap
    return cls


def unregister(name: str) -> None:
    """Remove a user's effect from the catalogue (the built-in ones stay)."""
    if name in BUILTIN_MODULES:
        raise ParameterError(f"effect {name!r} is built in and cannot be removed")
    EFFECTS.pop(name, None)
    REGISTRY.pop(name, None)


def _register_module(mod) -> type:
    cls = getattr(mod, "EFFECT", None)
    if cls is None:
        raise ParameterError(f"effect module {mod.__name__} defines no EFFECT")
    return register(cls, getattr(mod, "GAP", None), replace=True)


def load_effect_file(path) -> type:
    """Import a user's effect module from a file (it defines ``EFFECT`` and optionally
    ``GAP``) and register it; returns the effect class."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"effect file {str(path)!r} not found")
    spec = importlib.util.spec_from_file_location(f"vps_user_effect_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as e:          # a user's file: its error, in one line
        raise ParameterError(f"effect file {str(path)!r} failed to load: {type(e).__name__}: {e}") from None
    return _register_module(mod)


def gap_model(name: str) -> GapModel | None:
    """The gap model of catalogue effect ``name`` (None when it has none)."""
    return REGISTRY.get(name)


for _m in BUILTIN_MODULES:
    _register_module(importlib.import_module(f".{_m}", __name__))
for _f in filter(None, os.environ.get("VPS_EFFECTS_PATH", "").split(os.pathsep)):
    load_effect_file(_f)


def make_effect(name: str, **params) -> Effect:
    """Build a catalogue effect by name; unknown names or fields raise ParameterError."""
    if name not in EFFECTS:
        raise ParameterError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECTS))}")
    cls = EFFECTS[name]
    known = {f.name for f in fields(cls)}
    bad = sorted(set(params) - known)
    if bad:
        raise ParameterError(f"effect {name} has no parameter {', '.join(bad)}; parameters: "
                             f"{', '.join(sorted(known))}")
    return cls(**params)


def _parse_value(text: str):
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        v = float(text)
    except ValueError:
        return text.strip()
    return v


def parse_effect(spec: str) -> tuple[str, dict]:
    """``"NAME:param=value,param=value"`` (or ``NAME`` alone) -> (name, params).

    Examples
    --------
    >>> parse_effect("line_jitter:sigma_px=0.05,line_correlation=0.2")
    ('line_jitter', {'sigma_px': 0.05, 'line_correlation': 0.2})
    """
    name, _, rest = spec.partition(":")
    name = name.strip()
    params = {}
    for part in filter(None, (p.strip() for p in rest.replace(";", ",").split(","))):
        key, eq, val = part.partition("=")
        if not eq or not key.strip():
            raise ParameterError(f"effect parameter must be param=value, got {part!r} in {spec!r}")
        params[key.strip()] = _parse_value(val)
    if name not in EFFECTS:
        raise ParameterError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECTS))}")
    return name, params
