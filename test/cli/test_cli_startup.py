"""The command line's front door (issue 11): a registry that imports nothing heavy, only
the subcommand asked for, one-line errors and warnings, progress on long work."""
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from vps_analysis.cli import build_parser, main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
from analysis_samples import write_discs  # noqa: E402

HEAVY = ("matplotlib", "scipy", "cv2", "statsmodels", "mcap", "allantools", "numpy")


def _modules_after(code: str) -> set:
    out = subprocess.run([sys.executable, "-c", code + "; import sys; print(' '.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_importing_the_cli_and_listing_subcommands_imports_nothing_heavy():
    mods = _modules_after("import vps_analysis.cli as c; c.build_parser(['no-such-command'])")
    assert not {m.split(".")[0] for m in mods} & set(HEAVY), sorted(m for m in mods if m.split(".")[0] in HEAVY)


def test_a_bad_path_is_answered_before_any_heavy_import():
    code = ("import sys, io, contextlib; from vps_analysis.cli import main; "
            "e = io.StringIO(); rc = None\n"
            "with contextlib.redirect_stderr(e): rc = main(['pose', '/nope.mcap'])\n"
            "assert rc == 2 and 'does not exist' in e.getvalue(), e.getvalue()")
    mods = _modules_after(code)
    assert not {m.split(".")[0] for m in mods} & {"matplotlib", "scipy", "cv2", "statsmodels", "mcap"}


def test_only_the_asked_subcommand_is_imported_and_every_one_is_listed():
    listed = build_parser(["effects"])._subparsers._group_actions[0].choices
    full = build_parser()._subparsers._group_actions[0].choices
    assert set(listed) == set(full) and {"pose", "report", "effects", "simulate", "extract"} <= set(full)
    mods = _modules_after("import vps_analysis.cli as c; c.build_parser(['effects'])")
    assert "vps_analysis.commands.effects" in mods and "vps_analysis.commands.pose" not in mods


def test_estimator_choices_are_the_extractors(capsys):
    from vps_centroid.extract import ESTIMATORS
    with pytest.raises(SystemExit):
        main(["pose", "x.mcap", "--estimator", "nope"])
    err = capsys.readouterr().err
    assert all(repr(e) in err for e in ESTIMATORS)


def test_area_with_a_missing_recording_says_it_does_not_exist(capsys):
    assert main(["area", "/nope.mcap"]) == 2
    assert capsys.readouterr().err.strip() == "ERROR: recording '/nope.mcap' does not exist"


def test_truncated_recording_warning_is_one_clean_line(tmp_path, capsys, monkeypatch):
    from vps_centroid.sim.scene import camera_for_radius
    from vps_centroid.target import load_target
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pose"))
    from test_pose_cli import write_recording

    full = write_recording(tmp_path / "full.mcap", camera_for_radius(15, load_target()), n=40)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.7 * len(data))])
    # the interpreter's own display of a warning (pytest records them instead)
    monkeypatch.setattr(warnings, "showwarning", lambda m, c, f, n, file=None, line=None:
                        sys.stderr.write(warnings.formatwarning(m, c, f, n, line)))
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        main(["pose", str(cut), "--block-size", "4"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "truncated" in ln.lower() or "warn" in ln]
    assert lines and all(ln.startswith("WARNING: ") for ln in lines), lines
    assert not any("reader.py" in ln or "warnings.warn" in ln for ln in lines)


def test_centroids_topic_shows_progress_when_asked(tmp_path, capsys):
    from vps_analysis.series import series_from_recording
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((30, 2)), centroids=True, images=False)
    fs = series_from_recording(p, progress=True)
    assert fs.n_frames == 30 and "centroids" in capsys.readouterr().err        # a tqdm bar on stderr
    series_from_recording(p, progress=False)
    assert capsys.readouterr().err == ""


def test_image_topic_that_does_not_exist_is_an_error(tmp_path, capsys):
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((12, 2)), centroids=True, images=True)
    assert main(["repeatability", str(p), "--image-topic", "/nope"]) == 2
    assert "has no topic '/nope'" in capsys.readouterr().err


def test_source_images_without_images_says_what_there_is(tmp_path, capsys):
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((12, 2)), centroids=True, images=False)
    assert main(["repeatability", str(p), "--source", "images"]) == 2
    err = capsys.readouterr().err
    assert "no sensor_msgs/msg/Image topic to re-extract from, but it has the 'centroids' topic" in err
    assert "--source centroids" in err
    assert main(["repeatability", str(p), "--json", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["source"].startswith("centroids topic")


def test_demo_runs_on_the_users_ros_domain_id_and_says_so(tmp_path, capsys, monkeypatch):
    from vps_analysis import live_demo
    assert live_demo.resolve_domain(None, {"ROS_DOMAIN_ID": " 21 "}) == (21, "your ROS_DOMAIN_ID")
    assert live_demo.resolve_domain(7, {"ROS_DOMAIN_ID": "21"}) == (7, "as asked")
    d, origin = live_demo.resolve_domain(None, {})
    assert 60 <= d <= 99 and "ROS_DOMAIN_ID is not set" in origin
    for bad in ({"ROS_DOMAIN_ID": "abc"}, {"ROS_DOMAIN_ID": "300"}):
        with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
            live_demo.resolve_domain(None, bad)
    seen = {}

    def fake_pipeline(out, **kw):            # no processes: only what the demo would run on
        seen.update(kw)
        return {"recording": out / "live.mcap", "failed": ["stopped by the test"], "logs": {}}
    monkeypatch.setattr(live_demo, "run_pipeline", fake_pipeline)
    monkeypatch.setenv("ROS_DOMAIN_ID", "21")
    assert live_demo.main(["--out", str(tmp_path), "--seconds", "1"]) == 1
    assert seen["domain_id"] == 21
    assert "on ROS_DOMAIN_ID 21 (your ROS_DOMAIN_ID)" in capsys.readouterr().out
    monkeypatch.setenv("ROS_DOMAIN_ID", "999")
    assert live_demo.main(["--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("ERROR: your ROS_DOMAIN_ID must be in 0-101, got 999")
