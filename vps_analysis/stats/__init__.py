"""Statistics of centroid time series on plain arrays (seed paper section 3.2.2).

Pure functions returning frozen dataclasses; no I/O. See each module for its method.
"""
from .acf import Autocorrelation, acf_paper, acf_standard, autocorrelation, significance_level
from .allan import NOISE_SLOPES, AllanDeviation, allan_deviation, name_slope
from .analysis import AxisAnalysis, RecordingAnalysis, analyse, common_mode, summary_dict
from .area import AreaTrend, area_trend
from .basic import BlockStd, FeatureStats, Repeatability, block_means, block_std, repeatability
from .events import Drift, Shift, StepEvent, Warmup, drift, find_steps, warmup
from .graynoise import PixelMoments, RegionNoise, find_flat_regions, region_noise
from .period import Periodogram, PeriodResult, dominant_period, dominant_period_columns, sine_fit
from .randomness import Randomness, randomness
from .timebase import Gap, TimeBase, fill_gaps, regularize, timebase_from_stamps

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
