"""Detection limits of the gap diagnosis, measured over the scene x effect matrix
(``test/gap/matrix.py``; results in ``test/gap/matrix_results.json`` with the command that
made them): per effect, the smallest magnitude named in >= 90 % of the single-effect
recordings, or what the matrix reached so far. Printed by ``vps_analysis gap --help``.
"""
from __future__ import annotations

__all__ = ["DETECTION_LIMITS", "help_text"]

#: effect -> (parameter, limit or None, words); filled from the matrix results
DETECTION_LIMITS: dict = {}


def help_text() -> str:
    if not DETECTION_LIMITS:
        return "Detection limits: not measured yet (run test/gap/matrix.py)."
    lines = ["Detection limits (smallest magnitude named in >= 90 % of the matrix's single-effect recordings):"]
    for name, (param, lim, words) in DETECTION_LIMITS.items():
        lines.append(f"  {name:16s} {param} {lim if lim is not None else 'not reached'}  {words}")
    return "\n".join(lines)
