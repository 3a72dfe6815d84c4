"""The fleet page: one self-contained HTML page (the report's style) over the fleet table.

- per camera, each statistic over time (one figure per statistic, one line per camera);
- outlier recordings: a statistic whose robust z against the whole fleet exceeds
  :data:`Z_OUTLIER` (modified z of Iglewicz and Hoaglin, 0.6745 (v - median) / MAD);
- trends: per camera and statistic, Kendall's tau of the value against time with the
  Theil-Sen slope per day; a trend is flagged when its p-value is below 0.01 divided by the
  number of (camera, statistic) pairs tested (Bonferroni), so a fleet of steady cameras
  flags nothing with probability >= 99 %;
- the cameras whose gap verdict changed between consecutive recordings.

References
----------
B. Iglewicz and D. C. Hoaglin, *How to Detect and Handle Outliers*, ASQC 1993 (modified z,
threshold 3.5). P. K. Sen, "Estimates of the regression coefficient based on Kendall's
tau", JASA 63 (1968).
"""
from __future__ import annotations

import base64
import datetime as dt
import html
import io
import math
from pathlib import Path

import numpy as np

__all__ = ["STATISTICS", "Z_OUTLIER", "robust_z", "outliers", "trends", "verdict_changes", "write_fleet_page",
           "VERDICT_HOLD"]

#: (column, label with unit) of the statistics the page follows
STATISTICS = (("std_x_px", "std x (px)"), ("std_y_px", "std y (px)"), ("std_area_px2", "std area (px²)"),
              ("period_x_s", "period x (s)"), ("dropped_frames", "dropped frames"),
              ("allan_slope_x", "Allan slope x"), ("allan_slope_y", "Allan slope y"),
              ("gray_noise_levels", "gray noise (levels)"), ("gap", "gap"), ("gap_after", "gap after fit"),
              ("pose_std_x_mm", "pose std x (mm)"), ("pose_std_z_mm", "pose std z (mm)"),
              ("pose_reproj_rms_px", "reprojection rms (px)"))
#: |modified z| above which a recording's statistic is flagged (Iglewicz and Hoaglin)
Z_OUTLIER = 3.5
TREND_ALPHA = 0.01


def robust_z(values) -> np.ndarray:
    """Modified z of each value against all: 0.6745 (v - median) / MAD; NaN stays NaN. When
    the MAD is 0 (over half the values equal) the mean absolute deviation times 1.2533 is
    used instead, and 0 when that is 0 too.

    >>> robust_z([1.0, 1.1, 0.9, 1.0, 5.0]).round(2).tolist()
    [0.0, 0.67, -0.67, 0.0, 26.98]
    """
    v = np.asarray(values, float)
    ok = np.isfinite(v)
    z = np.full(v.shape, np.nan)
    if ok.sum() < 3:
        return z
    med = np.median(v[ok])
    mad = np.median(np.abs(v[ok] - med))
    if mad > 0:
        z[ok] = 0.6745 * (v[ok] - med) / mad
    else:
        mean_ad = np.mean(np.abs(v[ok] - med))
        z[ok] = (v[ok] - med) / (1.2533 * mean_ad) if mean_ad > 0 else 0.0
    return z


def _present(rows):
    """The statistics with >= 3 finite values that are not all equal."""
    out = []
    for c, lab in STATISTICS:
        v = [r[c] for r in rows if r.get(c) is not None and math.isfinite(r[c])]
        if len(v) >= 3 and max(v) > min(v):
            out.append((c, lab))
    return out


def _val(r, c):
    v = r.get(c)
    return float(v) if v is not None and math.isfinite(v) else np.nan


def outliers(rows, z_max: float = Z_OUTLIER) -> list[dict]:
    """(row index, camera, start, statistic, value, fleet median, z) of every |z| > ``z_max``,
    largest first."""
    out = []
    for c, lab in _present(rows):
        v = np.array([_val(r, c) for r in rows])
        z = robust_z(v)
        med = float(np.nanmedian(v))
        for i in np.flatnonzero(np.abs(np.nan_to_num(z)) > z_max):
            out.append({"row": int(i), "camera": rows[i]["camera_id"], "start": rows[i]["start_time"],
                        "statistic": c, "label": lab, "value": float(v[i]), "median": med, "z": float(z[i])})
    return sorted(out, key=lambda o: -abs(o["z"]))


def _days(rows):
    t = [r["start_time"] for r in rows]
    if any(x is None for x in t):
        return np.arange(len(rows), dtype=float)
    t0 = min(t)
    return np.array([(x - t0).total_seconds() / 86400.0 for x in t])


def trends(rows, alpha: float = TREND_ALPHA) -> list[dict]:
    """Per camera and statistic with >= 5 recordings: Kendall's tau against time, its p-value,
    the Theil-Sen slope per day and the change it implies over the camera's span relative to
    the fleet median; ``flagged`` when p < alpha / (number of tests)."""
    from scipy.stats import kendalltau, theilslopes

    by_cam = {}
    for r in rows:
        by_cam.setdefault(r["camera_id"], []).append(r)
    res = []
    stats = _present(rows)
    for cam, rs in sorted(by_cam.items(), key=lambda kv: str(kv[0])):
        rs = sorted(rs, key=lambda r: (r["start_time"] is None, r["start_time"] or dt.datetime.min))
        d = _days(rs)
        for c, lab in stats:
            v = np.array([_val(r, c) for r in rs])
            ok = np.isfinite(v)
            if ok.sum() < 5 or np.ptp(v[ok]) == 0:
                continue
            tau, p = kendalltau(d[ok], v[ok])
            slope = theilslopes(v[ok], d[ok])[0]
            fleet = float(np.nanmedian([_val(r, c) for r in rows]))
            span = float(d[ok].max() - d[ok].min())
            res.append({"camera": cam, "statistic": c, "label": lab, "tau": float(tau), "p": float(p),
                        "slope_per_day": float(slope), "n": int(ok.sum()),
                        "relative_change": float(slope * span / fleet) if fleet else float("nan")})
    for t in res:
        t["flagged"] = bool(t["p"] < alpha / max(len(res), 1))
    return res


#: a new gap verdict counts as a change of the camera when this many consecutive recordings
#: hold it; a verdict at its boundary flips for one recording and back (the fleet demo's
#: 120-frame recordings did: explained -> partly explained -> explained)
VERDICT_HOLD = 2


def _verdict_key(r):
    return r["gap_verdict"], tuple(r["gap_effects"] or ())


def verdict_changes(rows, hold: int = VERDICT_HOLD) -> list[dict]:
    """Per camera (by start time), each change of gap verdict or effects.

    Each item is ``{"camera", "from", "to", "kind", "n"}``: ``from`` is the last recording with
    the verdict held before, ``to`` the first with the new one, ``n`` how many consecutive
    recordings have it, and ``kind``:
    - ``change``: the new verdict held for at least ``hold`` recordings (it becomes the
      camera's verdict);
    - ``single``: fewer than ``hold`` recordings, then another verdict (a verdict at its boundary,
      not a change of the camera);
    - ``latest``: the newest recordings, fewer than ``hold`` so far (not yet confirmed).
    """
    by_cam = {}
    for r in rows:
        if r.get("gap_verdict"):
            by_cam.setdefault(r["camera_id"], []).append(r)
    out = []
    for cam, rs in sorted(by_cam.items(), key=lambda kv: str(kv[0])):
        rs = sorted(rs, key=lambda r: (r["start_time"] is None, r["start_time"] or dt.datetime.min))
        keys = [_verdict_key(r) for r in rs]
        held, last = keys[0], rs[0]
        i = 1
        while i < len(rs):
            if keys[i] == held:
                last = rs[i]
                i += 1
                continue
            n = 1
            while i + n < len(rs) and keys[i + n] == keys[i]:
                n += 1
            kind = "change" if n >= hold else ("latest" if i + n == len(rs) else "single")
            out.append({"camera": cam, "from": last, "to": rs[i], "kind": kind, "n": n})
            if kind == "change":
                held, last = keys[i], rs[i + n - 1]
            i += n
    return out


def _fig(rows, c, lab, flagged_rows) -> str:
    from ..plotting import new_figure, plt

    fig, ax = new_figure(9.0, 3.0)
    by_cam = {}
    for i, r in enumerate(rows):
        by_cam.setdefault(r["camera_id"], []).append(i)
    timed = all(r["start_time"] is not None for r in rows)
    for cam, idx in sorted(by_cam.items(), key=lambda kv: str(kv[0])):
        idx = sorted(idx, key=lambda i: (rows[i]["start_time"] if timed else i))
        x = [rows[i]["start_time"] if timed else i for i in idx]
        y = [_val(rows[i], c) for i in idx]
        ax.plot(x, y, marker="o", ms=3, lw=1, label=str(cam))
        bad = [(xx, yy) for i, xx, yy in zip(idx, x, y) if (i, c) in flagged_rows]
        if bad:
            ax.plot(*zip(*bad), ls="none", marker="o", ms=9, mfc="none", mec="red", mew=1.5)
    ax.set_ylabel(lab)
    ax.set_title(f"{lab} per camera (red rings: outliers, |robust z| > {Z_OUTLIER})", fontsize=9)
    if len(by_cam) <= 12:
        ax.legend(fontsize=7, ncol=min(6, len(by_cam)), loc="upper left")
    fig.autofmt_xdate()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def _g(v, fmt=".4g"):
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def _verdict_text(r) -> str:
    return r["gap_verdict"] + (f" ({', '.join(r['gap_effects'])})" if r["gap_effects"] else "")


def _when(t):
    if t is None:
        return ""
    return t.strftime("%Y-%m-%d") if (t.hour, t.minute, t.second) == (0, 0, 0) else t.strftime("%Y-%m-%d %H:%M")


def write_fleet_page(table, path, *, title: str = "Fleet") -> Path:
    """Write the fleet page of a fleet table (Parquet path or rows from
    :func:`~vps_analysis.batch.table.read_table`); figures embedded, no external resource."""
    from ..report.text import CSS
    from .table import read_table

    rows = read_table(table) if isinstance(table, (str, Path)) else list(table)
    e = html.escape
    path = Path(path)
    ok = [r for r in rows if r.get("camera_id") is not None]
    outl = outliers(ok)
    tr = trends(ok)
    flagged_t = [t for t in tr if t["flagged"]]
    every_change = verdict_changes(ok)
    changes = [c for c in every_change if c["kind"] == "change"]
    passing = [c for c in every_change if c["kind"] != "change"]
    failed = [(r, a) for r in rows for a in ("report", "gap", "pose") if r.get(f"{a}_status") == "failed"]
    cams = sorted({str(r["camera_id"]) for r in ok})
    starts = [r["start_time"] for r in ok if r["start_time"] is not None]
    span = f"{_when(min(starts))} to {_when(max(starts))}" if starts else "no start times"
    cards = [("recordings", str(len(rows))), ("cameras", str(len(cams))), ("time span", span),
             ("outliers", f"{len({o['row'] for o in outl})} recording(s)"),
             ("trending cameras", str(len({t['camera'] for t in flagged_t}))),
             ("verdict changes", str(len(changes))), ("failed", str(len(failed)))]
    parts = [f"<!doctype html><html lang=en><head><meta charset=utf-8><title>{e(title)}</title>"
             f"<style>{CSS}.bad{{background:#fdeaea}}</style></head><body>", f"<h1>{e(title)}</h1>",
             "<div class=key>" + "".join(f"<div class=card>{e(k)}<b>{e(v)}</b></div>" for k, v in cards) + "</div>"]
    parts.append("<h2>Cameras with a trend</h2>")
    if flagged_t:
        parts.append(f"<p>Kendall's tau of the statistic against time, per camera; flagged at p &lt; "
                     f"{TREND_ALPHA} / {len(tr)} tests (Bonferroni). Slope: Theil-Sen, per day.</p><table><tr>"
                     "<th>camera</th><th>statistic</th><th>recordings</th><th>tau</th><th>p</th>"
                     "<th>slope per day</th><th>change over the span / fleet median</th></tr>")
        for t in sorted(flagged_t, key=lambda t: t["p"]):
            parts.append(f"<tr class=bad><td>{e(str(t['camera']))}</td><td>{e(t['label'])}</td><td>{t['n']}</td>"
                         f"<td>{t['tau']:.2f}</td><td>{t['p']:.2g}</td><td>{_g(t['slope_per_day'])}</td>"
                         f"<td>{_g(100 * t['relative_change'], '+.0f')} %</td></tr>")
        parts.append("</table>")
    else:
        parts.append(f"<p>No camera has a statistic trending in time (Kendall's tau, p &lt; {TREND_ALPHA} / "
                     f"{len(tr)} tests).</p>")
    parts.append(f"<h2>Outlier recordings</h2><p>A statistic whose robust z against the whole fleet "
                 f"(0.6745 (value − median) / MAD) exceeds {Z_OUTLIER} in size.</p>")
    if outl:
        by_row = {}
        for o in outl:
            by_row.setdefault(o["row"], []).append(o)
        parts.append("<table><tr><th>camera</th><th>start</th><th>statistics flagged: value (fleet median, "
                     "robust z)</th><th>recording</th></tr>")
        for i, os_ in sorted(by_row.items(), key=lambda kv: -max(abs(o["z"]) for o in kv[1]))[:60]:
            r = ok[i]
            link = (f"<a href='{e(r['report_page'])}'>{e(r['recording'])}</a>" if r.get("report_page")
                    else e(r["recording"]))
            what = "; ".join(f"{o['label']} {_g(o['value'])} ({_g(o['median'])}, {o['z']:+.1f})" for o in os_)
            parts.append(f"<tr class=bad><td>{e(str(r['camera_id']))}</td><td>{e(_when(r['start_time']))}</td>"
                         f"<td>{e(what)}</td><td>{link}</td></tr>")
        parts.append("</table>" + (f"<p>… and {len(by_row) - 60} more recordings.</p>" if len(by_row) > 60 else ""))
    else:
        parts.append("<p>None.</p>")
    parts.append("<h2>Cameras whose gap verdict changed</h2>")
    if changes:
        parts.append("<table><tr><th>camera</th><th>before</th><th>verdict</th><th>after</th>"
                     "<th>verdict</th></tr>")
        for c in changes:
            a, b = c["from"], c["to"]

            parts.append(f"<tr><td>{e(str(c['camera']))}</td><td>{e(_when(a['start_time']))}</td>"
                         f"<td>{e(_verdict_text(a))}</td><td>{e(_when(b['start_time']))}</td>"
                         f"<td>{e(_verdict_text(b))}</td></tr>")
        parts.append("</table>")
    elif any(r.get("gap_verdict") for r in ok):
        parts.append("<p>No camera's verdict changed.</p>")
    if passing:
        parts.append(f"<p class=note>A change counts when {VERDICT_HOLD} consecutive recordings hold the new "
                     "verdict. Not counted: " + "; ".join(
                         f"{e(str(c['camera']))} {e(_when(c['to']['start_time']))}: {e(_verdict_text(c['to']))}"
                         + (" (the latest recording, not yet confirmed)" if c["kind"] == "latest"
                            else f" for {c['n']} recording{'s' if c['n'] > 1 else ''}, then back or on")
                         for c in passing) + ".</p>")
    else:
        parts.append("<p class=note>No gap diagnosis in this table (run the batch with --do gap).</p>")
    parts.append("<h2>Per camera, over time</h2>")
    flagged_rows = {(o["row"], o["statistic"]) for o in outl}
    for c, lab in _present(ok):
        parts.append(f"<div class=fig><img alt='{e(c)}' src='data:image/png;base64,{_fig(ok, c, lab, flagged_rows)}'>"
                     "</div>")
    if failed:
        parts.append("<h2>Failed</h2><table><tr><th>recording</th><th>analysis</th><th>error</th></tr>")
        for r, a in failed:
            parts.append(f"<tr class=bad><td>{e(r['path'])}</td><td>{a}</td><td>{e(r[f'{a}_error'] or '')}</td></tr>")
        parts.append("</table>")
    parts.append("<h2>All recordings</h2><table><tr><th>camera</th><th>start</th><th>std x (px)</th>"
                 "<th>std y (px)</th><th>std area (px²)</th><th>gap verdict</th><th>recording</th></tr>")
    bad_rows = {o["row"] for o in outl}
    for i, r in sorted(enumerate(ok), key=lambda ir: (str(ir[1]["camera_id"]), ir[1]["start_time"] or dt.datetime.min
                                                       .replace(tzinfo=dt.timezone.utc))):
        link = (f"<a href='{e(r['report_page'])}'>{e(r['recording'])}</a>" if r.get("report_page")
                else e(r["recording"]))
        parts.append(f"<tr{' class=bad' if i in bad_rows else ''}><td>{e(str(r['camera_id']))}</td>"
                     f"<td>{e(_when(r['start_time']))}</td><td>{_g(r.get('std_x_px'))}</td>"
                     f"<td>{_g(r.get('std_y_px'))}</td><td>{_g(r.get('std_area_px2'))}</td>"
                     f"<td>{e(r.get('gap_verdict') or '')}</td><td>{link}</td></tr>")
    parts.append("</table></body></html>")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(parts))
    return path
