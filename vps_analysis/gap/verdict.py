"""The gap diagnosis's one verdict, stated the same way everywhere (CLI line, JSON, report).

Exactly one of :data:`VERDICTS`:

``no gap``
    Nothing selected and the baseline's held-out gap is at the floor (below ``floor_hi``).
``explained``
    Effects selected and the held-out gap with them is at the floor (below ``floor_hi``), or
    it falls >= 95 % of the way to the floor with no held-out statistic left beyond 3
    standard errors; either way (when the held-out floor is known) the held-out gap falls
    >= 90 % of the way to the floor (:data:`CONFIRM_FALL`): the held-out data confirm them.
``partly explained``
    Effects selected, they lower the held-out gap, but it stays above the floor: the residual
    that remains is listed; or it was near the floor already and falls less than 90 % of the
    way (an effect seen in its own statistic, e.g. a cable's edge ratio at z 3-5 among ~100
    statistics, that the held-out data cannot confirm).
``unexplained``
    The gap is above the floor and no catalogue effect fits; where it lies is listed.
``cannot tell``
    The recording is too short (or has too few features) to tell the effects the data point
    to apart; the effects and the length that would do are listed.

:func:`sentence` writes the verdict as one line; :func:`parse` reads it back (the consistency
test holds the CLI line, the JSON and gap.md/gap.html to each other).
"""
from __future__ import annotations

import math

__all__ = ["VERDICTS", "decide", "sentence", "parse"]

VERDICTS = ("explained", "partly explained", "no gap", "unexplained", "cannot tell")


#: explained also when the held-out gap falls this far toward the floor and no held-out
#: statistic stays beyond 3 standard errors: what is left is the fitted parameters' own
#: uncertainty spread over the statistics, not a missing effect
EXPLAINED_FALL = 0.95
#: explained only when the held-out gap falls at least this far toward the floor (a held-out
#: gap already near the floor_hi before the effects, falling a third of the way, is the
#: noise of ~100 statistics, not a confirmation)
CONFIRM_FALL = 0.9


def decide(selected, heldout_before: float, heldout_after: float, heldout_floor_hi: float,
           cannot: list, *, heldout_floor: float | None = None, remaining=()) -> str:
    """The verdict from the selection and the held-out gap (see the module docstring)."""
    if cannot:
        return "cannot tell"
    if not selected:
        return "no gap" if heldout_before <= heldout_floor_hi else "unexplained"
    if heldout_floor is None:
        return "explained" if heldout_after <= heldout_floor_hi else "partly explained"
    fall = (heldout_before - heldout_after) / (heldout_before - heldout_floor) \
        if heldout_before > heldout_floor else 0.0
    if fall < CONFIRM_FALL:
        return "partly explained"
    if heldout_after <= heldout_floor_hi or (fall >= EXPLAINED_FALL and not remaining):
        return "explained"
    return "partly explained"


def _words(where, n=2) -> str:
    w = [x["words"] for x in where if x.get("stage")][:n]
    return "; ".join(w) if w else "a small excess spread over many statistics, none beyond 3 standard errors"


def sentence(verdict: str, diagnosis, *, where=(), remaining=(), cannot=(), modes: str = "") -> str:
    """One line: the verdict first, then what it rests on (``modes``: the residual's mode
    decomposition in words, :func:`vps_analysis.gap.modes.mode_sentence`, for the two
    verdicts that leave a residual)."""
    mt = f"; {modes}" if modes else ""
    if verdict not in VERDICTS:
        raise ValueError(verdict)
    names = ", ".join(diagnosis)
    if verdict == "no gap":
        return "no gap: the baseline simulation explains the recording"
    if verdict == "explained":
        return f"explained by {names}"
    if verdict == "partly explained":
        return f"partly explained by {names}; what remains: {_words(remaining)}{mt}"
    if verdict == "unexplained":
        return f"unexplained: no catalogue effect fits{mt}; the recording differs in {_words(where)}"
    c = cannot[0]
    more = f" (and {len(cannot) - 1} more)" if len(cannot) > 1 else ""
    need = c.get("frames_needed")
    tail = (f"; a recording of at least {int(need)} frames ({c['seconds_needed']:.0f} s) would tell"
            if need and math.isfinite(float(need)) else "")
    return f"cannot tell: {c['reason']}{more}{tail}"


def parse(text: str) -> str:
    """The verdict a line states (its first words), or '' when none."""
    t = text.strip().lower()
    for marker in ("verdict:",):
        if marker in t:
            t = t.split(marker, 1)[1].strip()
    for v in sorted(VERDICTS, key=len, reverse=True):
        if t.startswith(v):
            return v
    return ""


def check_outputs(cli_stdout: str, d: dict, md: str | None = None, page: str | None = None) -> list[str]:
    """Problems (empty: none) with the verdict as the CLI line, the JSON ``d`` and the
    report (gap.md text, gap.html text) state it: one of :data:`VERDICTS`, the same
    sentence in each, and no other verdict stated."""
    import html as _html
    bad = []
    v, text = d.get("verdict"), d.get("verdict_text", "")
    if v not in VERDICTS:
        bad.append(f"JSON verdict {v!r} is not one of {VERDICTS}")
    if parse(text) != v:
        bad.append(f"JSON verdict_text {text!r} does not state {v!r}")
    lines = [ln for ln in cli_stdout.splitlines() if ln.strip().lower().startswith("verdict:")]
    if len(lines) != 1:
        bad.append(f"CLI states {len(lines)} verdict lines, expected 1")
    elif lines[0].strip() != f"verdict: {text}":
        bad.append(f"CLI verdict line {lines[0].strip()!r} differs from the JSON's {text!r}")
    if "unexplained: true" in cli_stdout.lower() or "unexplained: false" in cli_stdout.lower():
        bad.append("CLI states a second verdict (unexplained: True/False)")
    if bool(d.get("unexplained")) != (v in ("unexplained", "partly explained")):
        bad.append(f"JSON unexplained={d.get('unexplained')} contradicts verdict {v!r}")
    for kind, doc in (("gap.md", md), ("gap.html", page)):
        if doc is None:
            continue
        plain = _html.unescape(doc).replace("**", "").replace("<b>", "").replace("</b>", "")
        stated = [ln for ln in plain.splitlines() if "verdict:" in ln.lower()]
        if not stated:
            bad.append(f"{kind} states no verdict")
            continue
        for ln in stated:
            rest = ln[ln.lower().index("verdict:") + len("verdict:"):].strip()
            if not rest.startswith(text) or parse(rest) != v:
                bad.append(f"{kind} verdict {ln.strip()[:120]!r} differs from {text!r}")
    return bad
