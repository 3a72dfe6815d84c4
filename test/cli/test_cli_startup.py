"""The command line's front door (issue 11): a registry that imports nothing heavy, only
the subcommand asked for, one-line errors and warnings, progress on long work."""
import subprocess
import sys

import pytest

from vps_analysis.cli import build_parser, main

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
