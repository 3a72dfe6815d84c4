"""``vps_analysis SUBCOMMAND ...``: the command-line front of the offline tool.

Subcommands are the modules of :mod:`vps_analysis.commands` (each: ``NAME``, ``HELP``,
``add_arguments(parser)``, ``run(args) -> int``), found by themselves: adding a module
adds a subcommand. Data goes to stdout, progress and logs to stderr; a user error is one
line ``ERROR: ...`` and exit code 2; a warning is one line ``WARNING: ...``.

Start-up is kept short: the list of subcommands is read from the modules' source
(``NAME``, ``HELP``) without importing them, only the subcommand asked for is imported,
and the command modules import their heavy dependencies (OpenCV, SciPy, matplotlib,
statsmodels, mcap) inside their functions, so ``--help`` and a bad path answer at once
(``bench/bench_cli.py``).
"""
from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import json
import pkgutil
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from vps_centroid.errors import VpsError

from . import commands

__all__ = ["main", "console_main", "build_parser", "write_json", "CliError", "require_path", "LazyChoices",
           "add_estimator_argument"]


class CliError(VpsError, ValueError):
    """A user error found by a subcommand: printed as one line, exit code 2."""


class LazyChoices(Sequence):
    """argparse ``choices`` read from ``module.name`` on first use (help, or a value to
    check), so that declaring ``--estimator`` does not import OpenCV."""

    def __init__(self, module: str, name: str):
        self._where = (module, name)
        self._items = None

    def _get(self):
        if self._items is None:
            self._items = tuple(getattr(importlib.import_module(self._where[0]), self._where[1]))
        return self._items

    def __getitem__(self, k):
        return self._get()[k]

    def __len__(self):
        return len(self._get())

    def __contains__(self, v):
        return v in self._get()

    def __iter__(self):
        return iter(self._get())

    def __repr__(self):
        return repr(self._get())


#: the estimators of :mod:`vps_centroid.extract`, for ``--estimator`` options
ESTIMATOR_CHOICES = LazyChoices("vps_centroid.extract", "ESTIMATORS")


def add_estimator_argument(p, *, flag: str = "--estimator", default: str | None = None, help: str = ""):
    """``--estimator`` with the choices of :mod:`vps_centroid.extract`, read only when
    help is shown or a value is checked (a metavar, so argparse need not list them)."""
    text = (help + "; " if help else "") + "one of %(choices)s" + (" (default %(default)s)" if default else "")
    return p.add_argument(flag, choices=ESTIMATOR_CHOICES, default=default, metavar="NAME", help=text)


def require_path(path, what: str = "recording") -> Path:
    """``path`` as a Path, or a CliError saying it does not exist (checked before any heavy
    import, so a mistyped path answers at once)."""
    p = Path(path)
    if not p.exists():
        raise CliError(f"{what} {str(path)!r} does not exist")
    return p


def _constants(path: Path) -> dict:
    """Module-level string constants NAME and HELP of a source file, without importing it."""
    out = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name) \
                and node.targets[0].id in ("NAME", "HELP"):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass                    # computed HELP: read it from the module when asked
    return out


def command_modules() -> dict[str, tuple[str, str | None]]:
    """{subcommand: (module name, HELP or None)} of every command module, sorted by name."""
    out = {}
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        modname = f"{commands.__name__}.{info.name}"
        spec = importlib.util.find_spec(modname)
        consts = _constants(Path(spec.origin)) if spec and spec.origin and spec.origin.endswith(".py") else {}
        if "NAME" not in consts:
            mod = importlib.import_module(modname)
            if not (hasattr(mod, "NAME") and hasattr(mod, "run")):
                continue
            consts = {"NAME": mod.NAME, "HELP": mod.HELP}
        out[consts["NAME"]] = (modname, consts.get("HELP"))
    return dict(sorted(out.items()))


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the subcommand named in it is imported and given its
    arguments (the others are listed by name and help only)."""
    parser = argparse.ArgumentParser(
        prog="vps_analysis",
        description="Offline analysis of circular-feature measurements: extraction, the seed "
                    "paper's experiments, recordings, reports and sim-to-real gap diagnosis.")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
    sub.required = True
    wanted = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name, (modname, help_text) in command_modules().items():
        if wanted is not None and name != wanted:
            if help_text is None:
                help_text = importlib.import_module(modname).HELP
            sub.add_parser(name, help=help_text)
            continue
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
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


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """``WARNING: message``: no source file or line (they mean nothing to a user); a
    warning of another library keeps its category's name."""
    own = category.__module__.split(".")[0] in ("vps_centroid", "vps_analysis")
    text = " ".join(str(message).split())
    return f"WARNING: {text}\n" if own else f"WARNING: {category.__name__}: {text}\n"


def _show_one_line(message, category, filename, lineno, file=None, line=None) -> None:
    print(_one_line_warning(message, category, filename, lineno), end="", file=file or sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    saved = warnings.formatwarning, warnings.showwarning
    warnings.formatwarning = _one_line_warning
    # shown on stderr as the command runs, also where a caller (pytest, a batch worker) has
    # installed its own recorder of warnings: the user of the command is the one to tell
    warnings.showwarning = _show_one_line
    try:
        return int(args._run(args) or 0)
    except (VpsError, FileNotFoundError) as exc:
        print(f"ERROR: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ERROR: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.formatwarning, warnings.showwarning = saved


def console_main() -> None:
    sys.exit(main())
