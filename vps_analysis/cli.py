"""``vps_analysis SUBCOMMAND ...``: the command-line front of the offline tool.

Subcommands are the modules of :mod:`vps_analysis.commands` (each: ``NAME``, ``HELP``,
``add_arguments(parser)``, ``run(args) -> int``). Data goes to stdout, progress and
logs to stderr; a user error is one line ``ERROR: ...`` and exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from pathlib import Path

from vps_centroid.errors import VpsError

from . import commands

__all__ = ["main", "console_main", "build_parser", "write_json", "CliError"]


class CliError(VpsError, ValueError):
    """A user error found by a subcommand: printed as one line, exit code 2."""


def _command_modules():
    mods = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return mods


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vps_analysis",
        description="Offline analysis of circular-feature measurements: extraction, the seed "
                    "paper's experiments, recordings, reports and sim-to-real gap diagnosis.")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
    sub.required = True
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def write_json(path: str | None, data) -> None:
    """Write ``data`` as JSON to ``path`` (``-`` for stdout); NaN becomes null."""
    if not path:
        return
    text = json.dumps(_clean(data), indent=2)
    if path == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")


def _clean(obj):
    import math

    import numpy as np
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings of a command are one line each, as its errors are."""
    print(f"WARNING: {message}", file=file or sys.stderr)


def main(argv: list[str] | None = None) -> int:
    import warnings

    parser = build_parser()
    args = parser.parse_args(argv)
    previous = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        return int(args._run(args) or 0)
    except (VpsError, FileNotFoundError) as exc:
        print(f"ERROR: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ERROR: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = previous


def console_main() -> None:
    sys.exit(main())
