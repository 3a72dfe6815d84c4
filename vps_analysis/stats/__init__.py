"""Statistics of centroid time series on plain arrays (seed paper section 3.2.2).

Pure functions returning frozen dataclasses; no I/O. See each module for its method.
"""
import importlib
import sys
import types

# Imported on first use (PEP 562): ``statsmodels`` and ``pandas`` (about 130 MB) only where a
# statistic needs them, not for a process that only re-extracts a series (its time base).
_LAZY = {
    "Autocorrelation": "acf",
    "acf_paper": "acf",
    "acf_standard": "acf",
    "autocorrelation": "acf",
    "significance_level": "acf",
    "NOISE_SLOPES": "allan",
    "AllanDeviation": "allan",
    "allan_deviation": "allan",
    "name_slope": "allan",
    "AxisAnalysis": "analysis",
    "RecordingAnalysis": "analysis",
    "analyse": "analysis",
    "common_mode": "analysis",
    "summary_dict": "analysis",
    "AreaTrend": "area",
    "area_trend": "area",
    "BlockStd": "basic",
    "FeatureStats": "basic",
    "Repeatability": "basic",
    "block_means": "basic",
    "block_std": "basic",
    "repeatability": "basic",
    "Drift": "events",
    "Shift": "events",
    "StepEvent": "events",
    "Warmup": "events",
    "drift": "events",
    "find_steps": "events",
    "warmup": "events",
    "PixelMoments": "graynoise",
    "RegionNoise": "graynoise",
    "find_flat_regions": "graynoise",
    "region_noise": "graynoise",
    "Periodogram": "period",
    "PeriodResult": "period",
    "dominant_period": "period",
    "dominant_period_columns": "period",
    "sine_fit": "period",
    "Randomness": "randomness",
    "randomness": "randomness",
    "Gap": "timebase",
    "TimeBase": "timebase",
    "fill_gaps": "timebase",
    "regularize": "timebase",
    "timebase_from_stamps": "timebase",
}


__all__ = [
    "Autocorrelation", "acf_paper", "acf_standard", "autocorrelation", "significance_level",
    "NOISE_SLOPES", "AllanDeviation", "allan_deviation", "name_slope",
    "AxisAnalysis", "RecordingAnalysis", "analyse", "common_mode", "summary_dict",
    "BlockStd", "FeatureStats", "Repeatability", "block_means", "block_std", "repeatability",
    "Drift", "Shift", "StepEvent", "Warmup", "drift", "find_steps", "warmup",
    "Periodogram", "PeriodResult", "dominant_period", "dominant_period_columns", "sine_fit",
    "AreaTrend", "area_trend", "PixelMoments", "RegionNoise", "find_flat_regions", "region_noise",
    "Randomness", "randomness",
    "Gap", "TimeBase", "fill_gaps", "regularize", "timebase_from_stamps",
]


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


class _Package(types.ModuleType):
    """The import system binds each loaded submodule to its name on this package; where a
    function has its module's name (``randomness``), the function keeps the name, as the
    eager ``from .randomness import randomness`` kept it."""

    def __setattr__(self, name, value):
        if isinstance(value, types.ModuleType) and _LAZY.get(name) == name:
            value = getattr(value, name, value)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
