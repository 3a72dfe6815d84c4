"""What a reader of ``vps_analysis report`` meets first (issue 11, item 8): a plain
conclusion, glossed jargon, no comparison claimed on a recording that cannot support one,
and figures that show what their captions say."""
import html as html_mod

import numpy as np
import pytest
from analysis_samples import write_discs

from vps_analysis import plotting
from vps_analysis.cli import main
from vps_analysis.report import figures

REPO_BAGS = __import__("pathlib").Path(__file__).resolve().parents[2] / "bags"


@pytest.fixture
def captured_figures(monkeypatch):
    """The matplotlib figures the report draws, kept open for inspection."""
    figs = {}
    real = figures.save_figure

    def keep(fig, path):
        figs[__import__("pathlib").Path(path).name] = fig
        fig.canvas.draw()
        return real(fig, path)
    monkeypatch.setattr(figures, "save_figure", keep)
    monkeypatch.setattr(plotting, "save_figure", keep)
    return figs


def test_ideal_recording_report_is_clean_and_claims_no_configuration(tmp_path, capsys, captured_figures):
    # pytest turns every warning into an error: this run gives no matplotlib/numpy warning
    out = tmp_path / "ideal"
    assert main(["report", str(REPO_BAGS / "ideal.mcap"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "nan %" not in text and "std 0: nothing to reduce" in text
    html = html_mod.unescape((out / "report.html").read_text())
    assert "<b>In short.</b> The circles were found at exactly the same place in all 15 images" in html
    assert "← closest" not in html and "No closest configuration named: the positions do not vary" in html
    md = (out / "report.md").read_text()
    assert "## In short" in md and "Closest configuration:" not in md
    # Fig. 5: one column (no "first 30 s" copy of a 1 s recording)
    assert len(captured_figures["fig5_timeseries.png"].axes) == 3
    assert "first 30 s" not in " ".join(a.get_title() for a in captured_figures["fig5_timeseries.png"].axes)


def test_short_noisy_recording_names_no_closest_configuration(tmp_path, capsys):
    p = tmp_path / "s.mcap"
    write_discs(p, np.random.default_rng(1).normal(0, 0.02, (60, 2)), centroids=True, images=False)
    assert main(["report", str(p), "--out", str(tmp_path / "s")]) == 0
    html = html_mod.unescape((tmp_path / "s" / "report.html").read_text())
    assert "No closest configuration named: only 60 frames" in html and "← closest" not in html
    assert "Too short to compare with the paper's set-ups" in html


def _long_with_dropout(path, n=1200):
    rng = np.random.default_rng(3)
    t = np.arange(n)
    s = np.c_[0.015 * np.sin(2 * np.pi * t / 75) + rng.normal(0, 0.01, n), rng.normal(0, 0.008, n)]
    s[500:800, 1] -= 1.0
    write_discs(path, s, centroids=True, images=False)


def test_long_recording_conclusion_glosses_and_marked_figures(tmp_path, captured_figures):
    p = tmp_path / "l.mcap"
    _long_with_dropout(p)
    out = tmp_path / "l"
    assert main(["report", str(p), "--out", str(out)]) == 0
    html = html_mod.unescape((out / "report.html").read_text())
    concl = html.split("<b>In short.</b>")[1].split("</div>")[0]
    assert "pixel horizontally" in concl and "every 5.0 s" in concl and "jumped by 1.00 pixel for 20 s" in concl
    assert "Of the paper's video set-ups it resembles vcr most" in concl
    assert "a guide, not a diagnosis" in html                        # the caveat with the closest name
    gloss = html.split("<p class=gloss>")[1].split("</p>")[0]          # right below the findings
    for term in ("common mode", "family-wise p", "Ljung-Box", "Allan deviation"):
        assert html.find(term) < html.find("<p class=gloss>") and f"<b>{term}</b>: " in gloss, term
    assert "Eq. (1): the paper's autocorrelation" in html and "Eq. (2): the paper's 95 % level" in html
    assert "Marked: 1 dropout(s) (red bands)" in html
    # Fig. 10: the per-frame line (1200 points) under the block means, the dropout band drawn
    ax_y = captured_figures["fig10_drift.png"].axes[1]
    assert max(len(line.get_xdata()) for line in ax_y.get_lines()) == 1200
    assert "dropout" in ax_y.get_legend_handles_labels()[1]
    # Fig. 5 of an 80 s recording: still one column (the zoom is for recordings >= 120 s)
    assert len(captured_figures["fig5_timeseries.png"].axes) == 3
    # Allan: every guide label inside the axes
    fig = captured_figures["allan.png"]
    ax = fig.axes[0]
    box = ax.get_window_extent()
    for t in ax.texts:
        bb = t.get_window_extent()
        assert box.x0 - 1 <= bb.x0 and bb.x1 <= box.x1 + 1 and box.y0 - 1 <= bb.y0 and bb.y1 <= box.y1 + 1, \
            t.get_text()


def test_fig3_with_one_region_is_not_a_lone_point_on_0_255(tmp_path, captured_figures):
    p = tmp_path / "img.mcap"
    write_discs(p, np.zeros((20, 2)), images=True, noise=1.0)
    assert main(["report", str(p), "--out", str(tmp_path / "r"), "--estimator", "weighted"]) == 0
    ax = captured_figures["fig3_gray_noise.png"].axes[0]
    lo, hi = ax.get_xlim()
    assert hi - lo <= 100                                # close up on the one level, not 0-255
    assert any("level 30: average" in t.get_text() for t in ax.texts)
    assert any("only 1 flat region" in t.get_text() for t in ax.texts)
