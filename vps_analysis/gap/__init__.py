"""Sim-to-real gap diagnosis (issue 7): where the baseline simulation fails, which
catalogue effect explains it, and how far the gap shrinks on held-out data.

>>> from vps_analysis.gap import measure, make_baseline, diagnose      # doctest: +SKIP
"""
from .baseline import Baseline, make_baseline, simulate
from .diagnose import Diagnosis, GapSpace, diagnose
from .measure import NoiseMeasurement, Observations, measure
from .signature import Selection, signature

__all__ = ["Baseline", "make_baseline", "simulate", "Diagnosis", "GapSpace", "diagnose", "NoiseMeasurement",
           "Observations", "measure", "Selection", "signature"]
