"""Words and tables of the repeatability analysis: the short human summary, the paper
comparison, the gray-level noise section, the Markdown and the self-contained HTML page.

References
----------
Seed paper sections 3.2.1 (gray-level noise, Fig. 3) and 3.2.2.
"""
from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..stats.analysis import RecordingAnalysis
from ..stats.basic import IDENTICAL_STD_PX
from .paper import CONFIGS, closest_config

__all__ = ["GrayNoiseSection", "summary_lines", "comparison_table", "findings", "conclusion", "write_markdown",
           "write_html", "GLOSSARY", "MIN_FRAMES_TO_COMPARE"]

#: fewer frames than this and no configuration of the paper is named as the closest: its
#: configurations differ in periods of 75-150 frames (5-10 s), which need several cycles
MIN_FRAMES_TO_COMPARE = 300

#: one-line glosses of the jargon, given where each term first appears on the page
GLOSSARY = {
    "eq. (1)": "the paper's autocorrelation: every lag sums the same N − M products over N σ², so r(0) = "
               "(N − M)/N, not 1",
    "eq. (2)": "the paper's 95 % level ±1.96/√(N − M − 1): a truly random series stays inside it 95 % of "
               "the time",
    "family-wise p": "the chance that noise alone makes the largest of all the peaks tried this high (every "
                     "frequency searched counted, not just this one)",
    "Ljung-Box": "a test of whether the first lags' autocorrelations, taken together, are larger than "
                 "chance (small p: not random)",
    "runs test": "counts runs above and below the median; too few or too many runs means not random",
    "common mode": "the mean over all circles of each one's deviation from its own mean: the motion the "
                   "whole image shares (sync, vibration)",
    "pathre16": "the paper's rendering of a circle: edge pixels' coverage sampled on a 16 × 16 sub-pixel "
                "grid",
    "Allan deviation": "the scatter of successive averages over τ frames; its slope says which kind of "
                       "noise dominates at that averaging time",
}

NOISE_TITLE = "Gray-level noise (section 3.2.1)"
NOISE_TEXT = ("Std of each pixel over the first images of the recording, in regions of nearly constant "
              "gray level: average, maximum and minimum per region, and the average with the rounding "
              "noise of whole gray levels (1/12 level², Sheppard) removed (the paper's Fig. 3; it found "
              "about 1 gray level or less, falling with intensity, at levels 55, 135, 200, 245).")


@dataclass(frozen=True)
class GrayNoiseSection:
    """The section 3.2.1 part of the report.

    Attributes
    ----------
    result : dict or None
        :func:`vps_analysis.commands.noise.analyse_recording`'s result (None: not computed).
    figure : Path or None
        The Fig. 3 style PNG.
    note : str
        Why it was not computed (empty when it was).
    """

    result: dict | None = None
    figure: Path | None = None
    note: str = ""

    def lines(self) -> list[str]:
        if self.result is None:
            return [self.note] if self.note else []
        from ..commands.noise import result_lines
        return ["gray-level noise (section 3.2.1): " + result_lines(self.result)[0]] + result_lines(self.result)[1:]

    def table(self) -> tuple[list[str], list[list[str]]]:
        head = ["region (x, y, w, h) px", "gray level", "average std", "max std", "min std",
                "average std, rounding removed"]
        rows = [[", ".join(str(v) for v in r.box), f"{r.level:.1f}", f"{r.mean_std:.3f}", f"{r.max_std:.3f}",
                 f"{r.min_std:.3f}", f"{r.mean_std_corrected:.3f}"] for r in self.result["regions"]]
        return head, rows

    def summary(self) -> str:
        r = self.result
        tr = r["trend_per_100_levels"]
        return (f"{r['n_images']} images, {len(r['regions'])} region(s); stds in gray levels (8-bit scale)"
                + (f"; trend {tr:+.3f} levels per 100 levels of intensity." if tr is not None else "."))


def _f(v, fmt=".4f", none="–"):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return none
    return format(v, fmt)


def findings(ra: RecordingAnalysis) -> list[str]:
    """One sentence per thing the analysis found (periods, randomness, dropouts, drift...)."""
    out = []
    tb = ra.timebase
    for name in ("x", "y", "area"):
        a = ra.axes[name]
        unit = "px" if name != "area" else "px²"
        if a.period is not None and a.period.n_frequencies > 0:
            p = a.period
            if p.significant:
                extra = " (fewer than 5 cycles in the record: a drift)" if p.period_frames > tb.n_slots / 5 else ""
                how = "" if p.method.startswith("common") else \
                    f" [found {p.method.split(';')[0]}: its phase differs between features, the mean cancels it]"
                also = "" if not p.others else "; also significant: " + ", ".join(
                    f"{q:.1f} frames" for q, _ in p.others)
                out.append(f"{name}: periodic, period {p.period_frames:.1f} frames = {p.period_s:.2f} s, "
                           f"amplitude {p.amplitude_px:.4f} {unit} (peak), family-wise p = {p.p_value:.1e}"
                           f"{extra}{how}{also}.")
            else:
                out.append(f"{name}: no significant period (largest peak at {p.candidate_period_frames:.1f} "
                           f"frames, p = {p.p_value:.2f} after {p.n_frequencies} frequencies).")
        if a.acf is not None:
            L = a.acf.last_significant_lag
            if L < 0:
                out.append(f"{name}: autocorrelation inside the 95 % level ±{a.acf.significance:.4f} from lag 1.")
            elif L >= a.acf.lags[-1]:
                out.append(f"{name}: autocorrelation significant at every lag up to {L} "
                           f"({L * tb.frame_period_s:.1f} s).")
            else:
                out.append(f"{name}: autocorrelation above the 95 % level up to lag {L} "
                           f"({L * tb.frame_period_s:.1f} s); {100 * a.acf.fraction_significant:.0f} % "
                           f"of lags 1-{a.acf.lags[-1]} beyond it.")
        if a.randomness is not None and np.isfinite(a.randomness.runs_p):
            r = a.randomness
            verdict = "consistent with a random sequence" if r.is_random() else "not a random sequence"
            out.append(f"{name}: common mode {verdict} (runs test p = {r.runs_p:.2g}, Ljung-Box({r.ljung_box_lags}) "
                       f"p = {r.ljung_box_p:.2g}).")
        if a.allan is not None and a.allan.regimes:
            keep = [r for k, r in enumerate(a.allan.regimes) if k == 0 or r[1] / r[0] >= 4]
            regs = "; ".join(f"{n} (slope {s:+.2f}) for tau {t0:g}-{t1:g} frames"
                             for t0, t1, s, n in keep)
            out.append(f"{name}: Allan deviation {regs}.")
        for d in a.dropouts:
            out.append(f"{name}: dropout at {d.start_s:.1f} s for {d.duration_s:.1f} s, offset "
                       f"{d.offset_px:+.3f} px.")
        for s in a.shifts:
            out.append(f"{name}: sudden lasting shift of {s.offset_px:+.3f} px at {s.time_s:.1f} s "
                       "(camera sag, a bumped target or cable?).")
        if a.warmup is not None and a.warmup.detected:
            w = a.warmup
            out.append(f"{name}: settling at the start: {w.amplitude_px:+.4f} px decaying with tau "
                       f"{w.tau_s / 60:.1f} min, settled after about {w.settling_s / 60:.1f} min "
                       "(the paper saw 25-30 min of warm-up).")
        if a.drift is not None and a.drift.slope_significant:
            out.append(f"{name}: linear trend {a.drift.slope_px_per_min:+.5f} px/min "
                       f"(± {a.drift.slope_se_px_per_min:.5f}).")
    return out


def structure(ra: RecordingAnalysis) -> str:
    """A one-line description in the words of the paper's configurations."""
    parts = []
    fp = ra.timebase.frame_period_s
    for k in ("x", "y"):
        p = _period(ra, k)
        if p:
            parts.append(f"{k} periodic, {p:.0f} images ({p * fp:.1f} s)")
    if not parts:
        parts.append("no periodicity")
    for k in ("x", "y"):
        a = ra.axes[k].acf
        if a is not None and 0 <= a.last_significant_lag < a.lags[-1] and not _period(ra, k):
            parts.append(f"{k} ACF above the level up to lag {a.last_significant_lag}")
        for d in ra.axes[k].dropouts:
            parts.append(f"{k} drops {d.offset_px:+.2f} px for {d.duration_s:.0f} s")
        for sh in ra.axes[k].shifts:
            parts.append(f"{k} shifts {sh.offset_px:+.3f} px")
    return "; ".join(parts)


def _period(ra, name):
    p = ra.axes[name].period
    return p.period_frames if p is not None and p.significant else None


def no_comparison_reason(ra: RecordingAnalysis) -> str:
    """Why no paper configuration is named as the closest ('' when one may be)."""
    rep = ra.repeatability
    n = ra.timebase.n_frames
    if not (np.isfinite(rep.std_x) and np.isfinite(rep.std_y)) or max(rep.std_x, rep.std_y) <= IDENTICAL_STD_PX:
        return "the positions do not vary at all (std 0: identical frames, e.g. a noiseless simulation)"
    if n < MIN_FRAMES_TO_COMPARE:
        return (f"only {n} frames: the configurations differ in periods of 75-150 frames, which need "
                f"at least {MIN_FRAMES_TO_COMPARE} frames to tell apart")
    return ""


def comparison_table(ra: RecordingAnalysis) -> tuple[list[str], list[list[str]], str]:
    """(header, rows, closest configuration name or ''): ours beside each configuration of
    3.2.2; no name when :func:`no_comparison_reason` gives a reason."""
    rep = ra.repeatability
    px = _period(ra, "x")
    drop = any(ra.axes[k].dropouts for k in ("x", "y"))
    best = "" if no_comparison_reason(ra) else closest_config(rep.std_x, rep.std_y, rep.std_area, px, drop)[0]
    head = ["", "std x (px)", "std y (px)", "std area (px²)", "period x (frames)", "structure"]
    rows = [["this recording", _f(rep.std_x), _f(rep.std_y), _f(rep.std_area, ".3f"),
             _f(px, ".1f", "none"), structure(ra)]]
    for c in CONFIGS:
        mark = " ← closest" if c.name == best else ""
        rows.append([f"paper: {c.name}{mark}", _f(c.std_x_px), _f(c.std_y_px), _f(c.std_area_px2, ".3f"),
                     _f(c.period_frames, ".0f", "none"), c.structure])
    return head, rows, best


def conclusion(ra: RecordingAnalysis) -> list[str]:
    """Two or three sentences for a reader who is not a specialist."""
    tb = ra.timebase
    rep = ra.repeatability
    dur = tb.t_s[-1] if len(tb.t_s) else 0.0
    if not (np.isfinite(rep.std_x) and np.isfinite(rep.std_y)):
        return [f"The recording ({tb.n_frames} frames) is too short to say how steady the measurement is."]
    if max(rep.std_x, rep.std_y) <= IDENTICAL_STD_PX:
        return [f"The circles were found at exactly the same place in all {tb.n_frames} images: this recording "
                "has no noise at all (typical of a noiseless simulation), so it says nothing about how "
                "repeatable a real camera is."]
    worst = max(rep.std_x, rep.std_y)
    out = [f"Over {dur:.0f} s ({tb.n_frames} images) the position of each circle varied by about "
           f"{rep.std_x:.3f} pixel horizontally and {rep.std_y:.3f} pixel vertically (one standard deviation), "
           f"about 1/{1 / worst:.0f} of a pixel at worst."]
    kinds = []
    for k in ("x", "y"):
        a = ra.axes[k]
        p = a.period
        if p is not None and p.significant:
            kinds.append(f"{'horizontal' if k == 'x' else 'vertical'} position swings back and forth every "
                         f"{p.period_s:.1f} s")
        for d in a.dropouts:
            kinds.append(f"the image jumped by {abs(d.offset_px):.2f} pixel for {d.duration_s:.0f} s")
        for sh in a.shifts:
            kinds.append(f"the image moved for good by {abs(sh.offset_px):.3f} pixel at {sh.time_s:.0f} s")
    b = ra.block
    avg = ""
    if b is not None and b.block_sizes.size > 1 and np.isfinite(b.reduction_x):
        avg = (f"Averaging {b.block_sizes[-1]} images reduces the variation by {100 * b.reduction_x:.0f} % "
               f"(purely random noise would give {100 * (1 - 1 / np.sqrt(b.block_sizes[-1])):.0f} %)")
    if kinds:
        out.append("It is not just random noise: " + "; ".join(kinds) + "." + (f" {avg}." if avg else ""))
    elif avg:
        out.append(f"No regular pattern was found. {avg}.")
    why = no_comparison_reason(ra)
    if why:
        out.append(f"Too short to compare with the paper's set-ups ({why}); record a few minutes for that.")
    else:
        _, _, best = comparison_table(ra)
        out.append(f"Of the paper's video set-ups it resembles {best} most (see the comparison below).")
    return out


def summary_lines(ra: RecordingAnalysis, source: str = "") -> list[str]:
    """The short human summary printed by ``repeatability`` and ``report``."""
    tb = ra.timebase
    rep = ra.repeatability
    lines = [f"{tb.n_frames} frames of {len(rep.features)} feature(s) from {source or 'arrays'}; "
             f"{tb.rate_hz:.3f} Hz, {tb.t_s[-1]:.1f} s, {tb.n_dropped} dropped frame(s)"]
    lines.append(f"average std over features: x {_f(rep.std_x)} px, y {_f(rep.std_y)} px, "
                 f"area {_f(rep.std_area, '.3f')} px^2 (paper's 'average standard deviations')")
    rc = ra.repeatability_clean
    if rc is not None:
        lines.append(f"  without the dropout intervals: x {_f(rc.std_x)} px, y {_f(rc.std_y)} px, "
                     f"area {_f(rc.std_area, '.3f')} px^2")
    b = ra.block
    if b is not None and b.block_sizes.size > 1:
        low = lambda r: f"{100 * r:.0f} % lower" if np.isfinite(r) else "std 0: nothing to reduce"  # noqa: E731
        lines.append(f"averaging M={b.block_sizes[-1]}: std x {_f(b.std_x[-1])} px "
                     f"({low(b.reduction_x)}), y {_f(b.std_y[-1])} px "
                     f"({low(b.reduction_y)}); white noise would give "
                     f"{100 * (1 - 1 / np.sqrt(b.block_sizes[-1])):.0f} %")
    lines += findings(ra)
    for w in ra.warnings:
        lines.append(f"note: {w}")
    return lines


def _closest_sentence(ra: RecordingAnalysis, best: str) -> str:
    why = no_comparison_reason(ra)
    if why:
        return f"No closest configuration named: {why}."
    return (f"Closest configuration: {best} (nearest in std x, y, area and period; a guide, not a "
            "diagnosis: different hardware can give the same numbers).")


def _md_table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _feature_rows(ra, limit=40):
    rows = []
    for f in ra.repeatability.features[:limit]:
        rows.append([str(f.id), _f(f.mean_x, ".3f"), _f(f.mean_y, ".3f"), _f(f.std_x), _f(f.std_y),
                     _f(f.std_area, ".3f"), str(f.n_frames)])
    return ["id", "mean x (px)", "mean y (px)", "std x (px)", "std y (px)", "std area (px²)", "frames"], rows


FIG_TEXT = {
    "timeseries": "x(t), y(t) and area(t) of a typical feature (the paper's Fig. 5).",
    "acf": "Autocorrelation by eq. (1) (solid, r(0) = (N−M)/N) and the standard estimate (dashed), "
           "with the eq. (2) 95 % level (the paper's Fig. 6). Eq. (1): " + GLOSSARY["eq. (1)"] + ". Eq. (2): "
           + GLOSSARY["eq. (2)"] + ".",
    "block_std": "Std of the N/M block means against M (the paper's Fig. 7), beside what white noise gives.",
    "allan": "Overlapping Allan deviation (" + GLOSSARY["Allan deviation"] + ") with the slopes of white (−½), "
             "flicker (0), random-walk (+½) and drift (+1) noise.",
    "periodogram": "Periodogram of the common-mode series with the red-noise background and the level a "
                   "peak must pass after accounting for every frequency tried.",
    "drift": "Common-mode position (thin: each frame; dots: block means), the paper's Fig. 10.",
}


def figure_text(ra: RecordingAnalysis, key: str) -> str:
    """The caption of one figure, saying what this recording's figure actually shows."""
    text = FIG_TEXT.get(key, "")
    if key == "drift":
        n_d = sum(len(ra.axes[k].dropouts) for k in ("x", "y"))
        n_s = sum(len(ra.axes[k].shifts) for k in ("x", "y"))
        if n_d or n_s:
            text += (f" Marked: {n_d} dropout(s) (red bands) and {n_s} lasting shift(s) (purple lines) found by "
                     "the change-point test.")
        else:
            text += " The change-point test found no dropout or lasting shift to mark."
        if any(not np.all(np.isfinite(v)) for v in ra.common.values()):
            text += (" Gray bands: stretches left out of the block means (dropped frames, or a dropout of the "
                     "other axis, which the analysis leaves out of both).")
    if key == "timeseries" and ra.timebase.t_s[-1] < 120.0:
        text += " (No separate first-30-s panels: the recording is short enough to show whole.)"
    return text


def write_markdown(ra: RecordingAnalysis, figs: dict, path: Path, *, title: str, source: str,
                   noise: GrayNoiseSection | None = None) -> Path:
    head, rows, best = comparison_table(ra)
    lines = [f"# {title}", "", f"Source: {source}", ""]
    lines += ["## In short", "", " ".join(conclusion(ra)), ""]
    lines += ["## Summary", ""] + [f"- {s}" for s in summary_lines(ra, source)] + [""]
    terms = _terms_in(" ".join(findings(ra)))
    if terms:
        lines += ["Terms: " + "; ".join(f"*{t}*: {GLOSSARY[t]}" for t in terms) + ".", ""]
    lines += ["## Comparison with the seed paper (section 3.2.2)", "", _closest_sentence(ra, best), ""] \
        + _md_table(head, rows) + [""]
    lines += ["## Figures", ""]
    for k, p in figs.items():
        lines += [f"![{k}]({Path(p).name})", "", figure_text(ra, k), ""]
    if noise is not None and (noise.result is not None or noise.note):
        lines += [f"## {NOISE_TITLE}", ""]
        if noise.result is None:
            lines += [noise.note, ""]
        else:
            nh, nr = noise.table()
            lines += [noise.summary(), ""] + _md_table(nh, nr) + [""]
            lines += [f"![gray_noise]({Path(noise.figure).name})", "", NOISE_TEXT, ""]
    fh, fr = _feature_rows(ra)
    lines += ["## Features", ""] + _md_table(fh, fr) + [""]
    path.write_text("\n".join(lines))
    return path


CSS = """body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}h1{font-size:1.6em;border-bottom:2px solid #ddd}h2{font-size:1.2em;
margin-top:1.8em;border-bottom:1px solid #eee}table{border-collapse:collapse;font-size:.85em;margin:.6em 0}
td,th{border:1px solid #ccc;padding:.25em .6em;text-align:right}td:first-child,th:first-child{text-align:left}
td:last-child{text-align:left}tr.ours{background:#eef6ff;font-weight:600}tr.best{background:#f3fbef}
.fig{margin:1em 0}.fig img{max-width:100%;border:1px solid #eee}.fig p{margin:.2em 0;color:#555;font-size:.9em}
.key{display:grid;grid-template-columns:repeat(auto-fit,minmax(200px,1fr));gap:.6em}
.card{border:1px solid #ddd;border-radius:6px;padding:.5em .8em}.card b{font-size:1.3em;display:block}
.note{color:#8a5a00}ul{padding-left:1.2em}.gloss{color:#555;font-size:.86em;margin-top:-.4em}
.conclusion{background:#f6f8fa;border-left:4px solid #4a7;padding:.6em 1em;margin:1em 0;font-size:1.05em}"""


def _terms_in(text: str) -> list[str]:
    """The glossary terms (eq. (1)/(2) have their own caption) used in ``text``, in order
    of first use."""
    hits = [(text.find(t), t) for t in GLOSSARY if not t.startswith("eq.") and t in text]
    return [t for _, t in sorted(hits)]


def write_html(ra: RecordingAnalysis, figs: dict, path: Path, *, title: str, source: str,
               noise: GrayNoiseSection | None = None) -> Path:
    """One self-contained page: figures embedded as base64 PNG, no external resource."""
    e = html.escape
    rep = ra.repeatability
    head, rows, best = comparison_table(ra)
    tb = ra.timebase
    px = _period(ra, "x")
    cards = [("std x", f"{_f(rep.std_x)} px"), ("std y", f"{_f(rep.std_y)} px"),
             ("std area", f"{_f(rep.std_area, '.3f')} px²"),
             ("period x", f"{px:.1f} frames" if px else "none significant"),
             *([("std y without dropouts", f"{_f(ra.repeatability_clean.std_y)} px")]
               if ra.repeatability_clean is not None else []),
             ("frames", f"{tb.n_frames} ({tb.n_dropped} dropped)"),
             ("duration", f"{tb.t_s[-1]:.1f} s at {tb.rate_hz:.2f} Hz")]
    parts = [f"<!doctype html><html lang=en><head><meta charset=utf-8><title>{e(title)}</title>"
             f"<style>{CSS}</style></head><body>", f"<h1>{e(title)}</h1>", f"<p>Source: {e(source)}</p>",
             "<div class=conclusion><b>In short.</b> " + e(" ".join(conclusion(ra))) + "</div>",
             "<div class=key>" + "".join(f"<div class=card>{e(k)}<b>{e(v)}</b></div>" for k, v in cards)
             + "</div>", "<h2>What the analysis found</h2><ul>"]
    found = findings(ra)
    for s in found:
        parts.append(f"<li>{e(s)}</li>")
    parts.append("</ul>")
    terms = _terms_in(" ".join(found))
    if terms:
        parts.append("<p class=gloss>" + "<br>".join(f"<b>{e(t)}</b>: {e(GLOSSARY[t])}" for t in terms) + "</p>")
    if ra.warnings:
        parts.append("<ul>" + "".join(f"<li class=note>note: {e(w)}</li>" for w in ra.warnings) + "</ul>")
    parts.append(f"<h2>Comparison with the seed paper (section 3.2.2)</h2><p>{e(_closest_sentence(ra, best))} "
                 f"The paper gives numbers, not figure data; ours are means over "
                 f"{len(rep.features)} feature(s).</p><table><tr>" + "".join(f"<th>{e(h)}</th>" for h in head)
                 + "</tr>")
    for i, r in enumerate(rows):
        cls = " class=ours" if i == 0 else (" class=best" if "closest" in r[0] else "")
        parts.append(f"<tr{cls}>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>")
    parts.append("</table><h2>Figures</h2>")
    for k, p in figs.items():
        data = base64.b64encode(Path(p).read_bytes()).decode()
        parts.append(f"<div class=fig><img alt='{e(k)}' src='data:image/png;base64,{data}'>"
                     f"<p>{e(figure_text(ra, k))}</p></div>")
    if noise is not None and (noise.result is not None or noise.note):
        parts.append(f"<h2>{e(NOISE_TITLE)}</h2>")
        if noise.result is None:
            parts.append(f"<p class=note>{e(noise.note)}</p>")
        else:
            nh, nr = noise.table()
            parts.append(f"<p>{e(noise.summary())}</p><table><tr>" + "".join(f"<th>{e(h)}</th>" for h in nh)
                         + "</tr>" + "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in nr)
                         + "</table>")
            data = base64.b64encode(Path(noise.figure).read_bytes()).decode()
            parts.append(f"<div class=fig><img alt='gray_noise' src='data:image/png;base64,{data}'>"
                         f"<p>{e(NOISE_TEXT)}</p></div>")
    fh, fr = _feature_rows(ra)
    parts.append("<h2>Features</h2><table><tr>" + "".join(f"<th>{e(h)}</th>" for h in fh) + "</tr>")
    for r in fr:
        parts.append("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>")
    parts.append("</table>")
    if len(rep.features) > len(fr):
        parts.append(f"<p>… and {len(rep.features) - len(fr)} more in summary.json.</p>")
    parts.append("</body></html>")
    path.write_text("\n".join(parts))
    return path
