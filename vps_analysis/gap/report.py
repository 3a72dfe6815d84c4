"""Report of the gap diagnosis: gap.md and gap.html (with PNG figures), for a reader who has
not read the code.

Order: the verdict (the same sentence as the CLI line and the JSON's ``verdict_text``), a
plain-language paragraph (what differs, what explains it, how sure), key numbers as cards,
then the details: where the recording differs (statistics in words), the effects fitted
(parameters in words), what this recording cannot reveal, and two figures: per-statistic
mismatch before and after the diagnosis (|z|, the band of "as predicted" shaded), and the
signature (Allan deviation and power of the whole-frame motion) of the recording, the
baseline and the fitted model. The page is styled like the repeatability report
(:mod:`vps_analysis.report.text`). A moving-target recording writes its own, shorter page
(:func:`write_moving_report`).
"""
from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from vps_centroid.sim.effects import REGISTRY

from .signature import stat_label

__all__ = ["write_report", "write_moving_report", "effect_words"]


def _f(v, nd=3):
    return f"{float(v):.{nd}g}"


def effect_words(name: str, params: dict) -> str:
    """A fitted effect's parameters in words: its module's ``GAP.words`` (from the registry)."""
    g = REGISTRY.get(name)
    fn = g.words if g is not None else None
    try:
        return fn(params) if fn else f"{name} {params}"
    except (KeyError, TypeError, ValueError):
        return f"{name} {params}"


def _plots(d: dict, stats: dict, out: Path, fps: float) -> list[tuple[str, str]]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = stats["names"]
    n_block = int(stats.get("block_len", 0) or 0)
    rec, base, after, u = (np.array(stats[k]) for k in ("recording", "baseline", "after", "u"))
    zb, za = np.abs(rec - base) / u, np.abs(rec - after) / u
    files = []
    order = np.argsort(-zb)[:30]
    fig, ax = plt.subplots(figsize=(9, max(4, 0.28 * len(order) + 1)))
    y = np.arange(len(order))
    lab_after = "with " + (", ".join(d["diagnosis"]) or "nothing added")
    ax.axvspan(0.01, 3, color="#e8f5e9", zorder=0, label="as predicted (|z| < 3)")
    ax.barh(y - 0.2, np.maximum(zb[order], 0.01), height=0.4, color="#c62828", label="baseline simulation")
    ax.barh(y + 0.2, np.maximum(za[order], 0.01), height=0.4, color="#1565c0", hatch="//", edgecolor="white",
            label=lab_after)
    ax.set_yticks(y, [stat_label(names[i], fps, n_block) for i in order], fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlim(0.1, max(10.0, float(zb[order].max()) * 2))
    ax.set_xlabel("mismatch |z| = |recording - simulation| / uncertainty (log scale)")
    ax.set_title("How far each statistic is from the simulation, before (red) and after (blue)", fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "gap_z.png", dpi=100)
    plt.close(fig)
    files.append(("gap_z.png", "Each row is one statistic of the recording, largest mismatch first. Red: against "
                  "the baseline simulation; blue: with the diagnosed effects added. Inside the green band the "
                  "simulation predicts the recording within its uncertainty."))
    fig, axs = plt.subplots(2, 2, figsize=(10, 7))
    for col, ax_name in enumerate(("x", "y")):
        for row, kind in enumerate(("adev", "psd")):
            a = axs[row, col]
            ks = [i for i, n in enumerate(names) if n.startswith(f"{kind}_{ax_name}_")]
            if not ks:
                a.set_visible(False)
                continue
            xs = np.array([int(names[i].split("_")[-1]) for i in ks], dtype=float)
            if kind == "adev":
                xs = xs / fps
            for vec, lab, c in ((rec, "recording", "k"), (base, "baseline simulation", "#c62828"),
                                (after, lab_after, "#1565c0")):
                v = np.exp(vec[ks])
                if lab == "recording":
                    lo, hi = np.exp(vec[ks] - u[ks]), np.exp(vec[ks] + u[ks])
                    a.errorbar(xs, v, yerr=[v - lo, hi - v], fmt="o-", color=c, label=lab, ms=4)
                else:
                    a.plot(xs, v, "s--", color=c, label=lab, ms=3)
            a.set_yscale("log")
            if kind == "adev":
                a.set_xscale("log")
                a.set_xlabel("averaging time (s)")
                a.set_ylabel(f"whole-frame {ax_name} motion: Allan deviation (px)")
            else:
                a.set_xlabel("period band (0 = longest periods)")
                a.set_ylabel(f"whole-frame {ax_name} motion: power (px² per bin)")
            a.legend(fontsize=7)
            a.grid(alpha=0.3)
    fig.suptitle("Whole-frame motion: recording (with its uncertainty) against the simulations")
    fig.tight_layout()
    fig.savefig(out / "gap_signature.png", dpi=100)
    plt.close(fig)
    files.append(("gap_signature.png", "How the whole frame moves, at each averaging time (top) and in each band "
                  "of periods (bottom). Where the black points leave the red line the baseline simulation misses "
                  "something; the blue line is the simulation with the diagnosed effects."))
    return files


def _paragraph(d: dict) -> str:
    b = d.get("baseline", {})
    g = b.get("gray_noise", {})
    n = d.get("n_frames")
    fps = b.get("fps", 15.0)
    dur = f"{n} frames ({n / fps:.0f} s)" if n else "the recording"
    bl = b.get("name", "ideal")
    bl_words = ("the ideal camera (area sampling, rounding, the measured gray noise)" if bl == "ideal"
                else f"the simulator configuration '{bl}'")
    diff = [w["words"] for w in d.get("where", []) if w.get("stage")][:3]
    s = (f"{dur.capitalize()} were compared with a simulation of the same scene by {bl_words}: the camera from "
         f"the recording's CameraInfo, the target's pose fitted, plate and circle at gray "
         f"{b.get('plate_level', float('nan')):.0f} / {b.get('circle_level', float('nan')):.0f}, gray noise "
         f"{g.get('sigma_gray', float('nan')):.2f} levels. ")
    s += (f"What differs: {'; '.join(diff)}. " if diff else "No statistic differs beyond its uncertainty. ")
    sel = [e for e in d.get("effects", []) if e.get("selected")]
    if sel:
        s += "What explains it: " + "; ".join(effect_words(e["name"], e["params"]) for e in sel) + ". "
    h = d["heldout"]
    s += (f"How sure: on data the fit did not see ({h['split']}), the mismatch goes from {h['gap_before']:.3g} to "
          f"{h['gap_after']:.3g}, where two simulations of the same scene differ by {h['floor']:.3g} "
          f"(a mismatch below {h['floor_hi']:.3g} is as good as a simulation can do).")
    return s


def _render(title: str, verdict_text: str, paragraph: str, cards, sections, figs, out: Path) -> Path:
    from ..report.text import CSS
    e = html.escape
    md = [f"# {title}", "", f"**Verdict: {verdict_text}**", "", paragraph, ""]
    md += [f"- {k}: {v}" for k, v in cards] + [""]
    page = [f"<!doctype html><html lang=en><head><meta charset=utf-8><title>{e(title)}</title>"
            f"<style>{CSS}.verdict{{font-size:1.25em;padding:.6em .9em;border-radius:6px;background:#f4f6fb;"
            f"border-left:6px solid #1565c0}}</style></head><body>", f"<h1>{e(title)}</h1>",
            f"<p class=verdict>Verdict: <b>{e(verdict_text)}</b></p>", f"<p>{e(paragraph)}</p>",
            "<div class=key>" + "".join(f"<div class=card>{e(k)}<b>{e(v)}</b></div>" for k, v in cards) + "</div>"]
    for head, kind, rows in sections:
        if not rows:
            continue
        md += [f"## {head}", ""]
        page.append(f"<h2>{e(head)}</h2>")
        if kind == "list":
            md += [f"- {r}" for r in rows] + [""]
            page.append("<ul>" + "".join(f"<li>{e(r)}</li>" for r in rows) + "</ul>")
        else:
            hdr, body = rows
            md += ["| " + " | ".join(hdr) + " |", "|" + "---|" * len(hdr)]
            md += ["| " + " | ".join(r) + " |" for r in body] + [""]
            page.append("<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in hdr) + "</tr>"
                        + "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in body)
                        + "</table>")
    if figs:
        md += ["## Figures", ""]
        page.append("<h2>Figures</h2>")
        for f, cap in figs:
            md += [f"![{f}]({f})", "", cap, ""]
            data = base64.b64encode((out / f).read_bytes()).decode()
            page.append(f"<div class=fig><img alt='{e(f)}' src='data:image/png;base64,{data}'><p>{e(cap)}</p></div>")
    page.append("</body></html>")
    (out / "gap.md").write_text("\n".join(md) + "\n")
    p = out / "gap.html"
    p.write_text("\n".join(page))
    return p


def write_report(d: dict, stats: dict, out_dir, *, fps: float, title: str = "Sim-to-real gap") -> Path:
    """Write ``gap.md``, ``gap.html`` and figures into ``out_dir``; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = _plots(d, stats, out, fps) if stats.get("names") else []
    h = d["heldout"]
    cards = [("mismatch before", f"{d['gap']:.3g}"),
             ("mismatch after", f"{d['gap_after']:.3g}"), ("simulation vs simulation", f"{d['floor']:.3g}"),
             ("held out: before / after", f"{h['gap_before']:.3g} / {h['gap_after']:.3g}")]
    if d.get("n_frames"):
        cards.append(("frames", str(d["n_frames"])))
    where = [f"{w['words']} (z = {w['z']:.1f}; points to: {w['stage'] or 'as predicted'})" for w in d["where"][:15]]
    sel = [e for e in d["effects"] if e.get("selected")]
    expl = [f"{effect_words(e['name'], e['params'])}. Mismatch {e['gap_before']:.3g} -> {e['gap_after']:.3g}; held "
            f"out {e['heldout_gap_before']:.3g} -> {e['heldout_gap_after']:.3g} ({e['split']})" for e in sel]
    others = [e for e in d["effects"] if not e.get("selected")]
    tab = (["effect tried (not selected)", "in words", "mismatch after", "held out after", "note"],
           [[e["name"], effect_words(e["name"], e["params"]), f"{e['gap_after']:.3g}", f"{e['heldout_gap_after']:.3g}",
             e.get("note", "")] for e in others])
    cannot = [f"{c['reason']} (effects: {', '.join(c['effects'])})" for c in d.get("cannot_tell", [])]
    sections = [("What this recording cannot tell", "list", cannot),
                ("Where the recording differs from the simulation", "list", where),
                ("What explains it", "list", expl),
                ("What remains after the diagnosis (held out)", "list",
                 [f"{w['words']} (z = {w['z']:.1f})" for w in d.get("remaining", [])[:10]]),
                ("Causes outside the catalogue", "list", d.get("confounders", [])),
                ("Other effects tried", "table", tab if others else None),
                ("Not looked for or not identifiable", "list",
                 [f"{k}: {v}" for k, v in d.get("not_identifiable", {}).items()])]
    return _render(title, d["verdict_text"], _paragraph(d), cards, sections, figs, out)


def write_moving_report(d: dict, out_dir, *, title: str = "Sim-to-real gap (moving target)") -> Path:
    """The report of :func:`vps_analysis.gap.moving.diagnose_moving`'s result."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    e0 = d["effects"][0]
    para = (f"The target moves in this recording ({d['n_frames_used']} frames with enough circles), so whole-frame "
            f"motion is the target's own and the temporal effects cannot be told from it. Each frame's circles were "
            f"compared with a simulation of that frame at its fitted pose (gray levels {d['levels'][0]:.0f} / "
            f"{d['levels'][1]:.0f}, noise {d['noise_gray']:.2f} levels). The residual after the pose fit gives a "
            f"mismatch of {e0['gap_before']:.3g} against {d['floor']:.3g} between simulations; lens "
            f"distortion k1 = {e0['params']['k1']:+.4f} takes it to {e0['gap_after']:.3g} (held out on interleaved "
            f"frames: {e0['heldout_gap_before']:.3g} -> {e0['heldout_gap_after']:.3g}).")
    cards = [("frames used", str(d["n_frames_used"])),
             ("mismatch before / after", f"{e0['gap_before']:.3g} / {e0['gap_after']:.3g}"),
             ("simulation vs simulation", f"{d['floor']:.3g}")]
    where = [f"{w['words']} (z = {w['z']:.1f})" for w in d["where"]]
    sections = [("Where the recording differs from the simulation", "list", where),
                ("Causes outside the catalogue", "list", d.get("confounders", [])),
                ("Not identifiable with a moving target", "list",
                 [f"{k}: {v}" for k, v in d.get("not_identifiable", {}).items()])]
    return _render(title, d["verdict_text"], para, cards, sections, [], out)
