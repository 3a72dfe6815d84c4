"""Detection limits of the gap diagnosis, measured over the scene x effect matrix
(``test/gap/matrix.py``; results in ``test/gap/matrix_results.json`` with the command that
made them): per effect, the smallest magnitude named in >= 90 % of the single-effect
recordings, or what the matrix reached so far. Printed by ``vps_analysis gap --help``.
"""
from __future__ import annotations

__all__ = ["DETECTION_LIMITS", "help_text"]

#: effect -> (parameter, limit or None, words); filled from the matrix results of
#: ``test/gap/matrix.py --sample 120 --seed 1 --short-first (25 of 120, 300-750 frames at 320x240)``
#: (a partial run: few recordings per magnitude, see issue 18's note)
DETECTION_LIMITS: dict = {
    "line_jitter": ("sigma_px", 0.012, "named at 0.012: 2/2, 0.035: 1/1, 0.12: 2/2"),
    "sync_wobble": ("amplitude_x_px", 0.003, "named at 0.003: 1/1, 0.01: 1/1"),
    "slow_drift": ("amplitude_px", None, "no single-effect recording of it finished yet"),
    "dropout": ("offset_y_px", 0.03, "named at 0.03: 1/1, 0.1: 2/2"),
    "vibration": ("sigma_x_px", 0.02, "named at 0.02: 2/2"),
    "lens_distortion": ("k1", None, "named at 0.01: 0/1"),
    "lowpass": ("cutoff_hz", None, "named at 6e+06: 0/1, 3e+06: 0/1"),
    "coherent_noise": ("amplitude_mv", None, "named at 3: 0/1"),
}


def help_text() -> str:
    if not DETECTION_LIMITS:
        return "Detection limits: not measured yet (run test/gap/matrix.py)."
    lines = ["Detection limits (smallest magnitude named in >= 90 % of the matrix's single-effect recordings; "
             "provisional: 1-2 recordings per magnitude so far, 300-750 frames at 320x240):"]
    for name, (param, lim, words) in DETECTION_LIMITS.items():
        lines.append(f"  {name:16s} {param} {lim if lim is not None else 'not reached'}  {words}")
    return "\n".join(lines)
