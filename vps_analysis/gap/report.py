"""Report section of the gap diagnosis: Markdown + HTML with PNG figures.

Figures: per-statistic z bars before and after the selected effects; the signature
(Allan deviation and periodogram bands of the common mode, per axis) of the recording
beside the baseline and the fitted model, with the uncertainty as error bars.
"""
from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

__all__ = ["write_report"]


def _plots(d: dict, stats: dict, out: Path, fps: float) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .signature import stat_info

    names = stats["names"]
    rec, base, after, u = (np.array(stats[k]) for k in ("recording", "baseline", "after", "u"))
    zb, za = (rec - base) / u, (rec - after) / u
    files = []
    order = np.argsort(-np.abs(zb))[:40]
    fig, ax = plt.subplots(figsize=(8, max(4, 0.22 * len(order))))
    y = np.arange(len(order))
    ax.barh(y + 0.2, zb[order], height=0.4, label="baseline", color="tab:red")
    ax.barh(y - 0.2, za[order], height=0.4, label="with " + (", ".join(d["diagnosis"]) or "nothing added"),
            color="tab:blue")
    ax.set_yticks(y, [names[i] for i in order], fontsize=7)
    ax.invert_yaxis()
    ax.axvline(3, color="k", lw=0.5, ls="--")
    ax.axvline(-3, color="k", lw=0.5, ls="--")
    ax.set_xscale("symlog", linthresh=3)
    ax.set_xlabel("z = (recording - model) / uncertainty")
    ax.set_title(f"Per-statistic z (40 largest); gap {d['gap']:.3g} -> {d['gap_after']:.3g}, floor {d['floor']:.3g}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "gap_z.png", dpi=110)
    plt.close(fig)
    files.append("gap_z.png")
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
            for vec, lab, c in ((rec, "recording", "k"), (base, "baseline", "tab:red"), (after, "fitted model", "tab:blue")):
                v = np.exp(vec[ks])
                if lab == "recording":
                    lo, hi = np.exp(vec[ks] - u[ks]), np.exp(vec[ks] + u[ks])
                    a.errorbar(xs, v, yerr=[v - lo, hi - v], fmt="o-", color=c, label=lab, ms=3)
                else:
                    a.plot(xs, v, "s--", color=c, label=lab, ms=3)
            a.set_yscale("log")
            if kind == "adev":
                a.set_xscale("log")
                a.set_xlabel("averaging time tau (s)")
                a.set_ylabel(f"Allan deviation of common-mode {ax_name} (px)")
            else:
                a.set_xlabel("period band (0 = longest periods)")
                a.set_ylabel(f"common-mode {ax_name} power (px^2 per bin)")
            a.legend(fontsize=7)
            a.grid(alpha=0.3)
    fig.suptitle("Signature: recording vs baseline vs fitted model")
    fig.tight_layout()
    fig.savefig(out / "gap_signature.png", dpi=110)
    plt.close(fig)
    files.append("gap_signature.png")
    _ = stat_info
    return files


def write_report(d: dict, stats: dict, out_dir, *, fps: float, title: str = "Sim-to-real gap") -> Path:
    """Write ``gap.md``, ``gap.html`` and figures into ``out_dir``; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = _plots(d, stats, out, fps) if stats.get("names") else []
    lines = [f"# {title}", "",
             f"Gap (mean z^2 over {len(stats.get('names', []))} statistics): **{d['gap']:.3g}** against the "
             f"baseline, **{d['gap_after']:.3g}** with the diagnosis; floor (baseline vs baseline) "
             f"{d['floor']:.3g}.", "",
             f"Diagnosis: **{', '.join(d['diagnosis']) or 'nothing: the baseline explains the recording'}**; "
             f"unexplained: **{d['unexplained']}**.", "",
             f"Held out ({d['heldout']['split']}): {d['heldout']['gap_before']:.3g} -> "
             f"{d['heldout']['gap_after']:.3g} (floor {d['heldout']['floor']:.3g}).", "", "## Where", ""]
    for w in d["where"][:15]:
        lines.append(f"- {w['words']} (z = {w['z']:.1f}; {w['stage'] or 'as predicted'})")
    lines += ["", "## Which (ranked)", "", "| effect | params | gap before | after | held-out before | after | split |",
              "|---|---|---|---|---|---|---|"]
    for e in d["effects"]:
        ps = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in e["params"].items())
        lines.append(f"| {e['name']}{' (selected)' if e.get('selected') else ''} | {ps} | {e['gap_before']:.3g} | "
                     f"{e['gap_after']:.3g} | {e['heldout_gap_before']:.3g} | {e['heldout_gap_after']:.3g} | "
                     f"{e['split']} |")
    if d.get("confounders"):
        lines += ["", "## Confounders outside the catalogue", ""] + [f"- {c}" for c in d["confounders"]]
    if d.get("remaining"):
        lines += ["", "## Remaining after the diagnosis (held out)", ""] + [f"- {w['words']} (z = {w['z']:.1f})"
                                                                              for w in d["remaining"][:10]]
    lines += ["", "## Not identifiable / not fitted", ""] + [f"- {k}: {v}" for k, v in d.get("not_identifiable", {}).items()]
    lines += [""] + [f"![{f}]({f})" for f in files]
    md = "\n".join(lines) + "\n"
    (out / "gap.md").write_text(md)
    body = []
    for ln in lines:
        if ln.startswith("# "):
            body.append(f"<h1>{html.escape(ln[2:])}</h1>")
        elif ln.startswith("## "):
            body.append(f"<h2>{html.escape(ln[3:])}</h2>")
        elif ln.startswith("- "):
            body.append(f"<li>{html.escape(ln[2:])}</li>")
        elif ln.startswith("|"):
            if set(ln) <= set("|-"):
                continue
            cells = [html.escape(c.strip()) for c in ln.strip("|").split("|")]
            body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        elif ln.startswith("!["):
            f = ln[ln.index("(") + 1:-1]
            body.append(f'<p><img src="{html.escape(f)}" style="max-width:100%"></p>')
        elif ln:
            body.append(f"<p>{html.escape(ln).replace('**', '')}</p>")
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>gap</title><style>body{font-family:sans-serif;"
            "max-width:1000px;margin:auto} td{border:1px solid #ccc;padding:2px 6px;font-size:90%}</style></head><body>"
            + "\n".join(body).replace("</li>\n<tr>", "</li>\n<table><tr>") + "</body></html>")
    page = _tables(page)
    p = out / "gap.html"
    p.write_text(page)
    _ = math
    return p


def _tables(page: str) -> str:
    """Wrap runs of <tr> lines in <table>."""
    out, inside = [], False
    for ln in page.split("\n"):
        if ln.startswith("<tr>") and not inside:
            out.append("<table>")
            inside = True
        if not ln.startswith("<tr>") and inside:
            out.append("</table>")
            inside = False
        out.append(ln.replace("<table><tr>", "<tr>"))
    if inside:
        out.append("</table>")
    return "\n".join(out)
