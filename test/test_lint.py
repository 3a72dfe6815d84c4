"""The linter is part of the test command: `ruff check` (rules in ruff.toml) passes on the tree.

`make test` runs it first as well; this test keeps `pytest` alone honest about it.
"""
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _ruff():
    beside = Path(sys.executable).with_name("ruff")
    return str(beside) if beside.exists() else shutil.which("ruff")


def test_ruff_check_passes_on_the_tree():
    ruff = _ruff()
    assert ruff, "ruff is not installed: it is in the test extras (pip install -e '.[test]')"
    out = subprocess.run([ruff, "check", "--no-cache", "--output-format", "concise", str(ROOT)],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_config_selects_the_defended_rules():
    text = (ROOT / "ruff.toml").read_text()
    for rule in ('"F"', '"E"', '"I"', '"B"'):
        assert rule in text
