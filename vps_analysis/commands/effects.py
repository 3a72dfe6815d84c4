"""``vps_analysis effects [NAME...]``: the effect catalogue with every parameter, its
default, unit and allowed range, for ``simulate --effect NAME:param=value``.

Read from the effect classes themselves (one source of truth, nothing kept by hand here):
the dataclass fields give the names, types and defaults, the numpydoc ``Parameters``
section of each class docstring gives the meaning, unit and range (a test checks that the
documented ranges are the ones the classes' validation enforces).
"""
from __future__ import annotations

import dataclasses
import inspect
import re

from ..cli import CliError, write_json

NAME = "effects"
HELP = "list the simulator's effects with their parameters (units, ranges, defaults)"
DESCRIPTION = __doc__

#: the units-in-names convention (STYLE.md): a name's suffix -> its unit; other names take
#: the unit the docstring gives in parentheses
_SUFFIX_UNITS = (("_per_gray", "gray levels per gray level"), ("_px", "px"), ("_s", "s"), ("_hz", "Hz"),
                 ("_mv", "mV"), ("_vpp", "V peak-to-peak"), ("_v", "V"), ("_m", "m"), ("_rad", "rad"),
                 ("_gray", "8-bit gray levels"))
_RANGE = re.compile(r"in\s+[\[(][^\])]*[\])]|[<>]=?\s*-?\d+(?:\.\d+)?(?:e-?\d+)?")
_NOT_UNIT = re.compile(r"\b(see|for|default|or|the)\b", re.I)


def add_arguments(p) -> None:
    p.add_argument("names", nargs="*", metavar="NAME", help="effects to show (default: all)")
    p.add_argument("--json", metavar="F", help="write the catalogue as JSON to F ('-' for stdout)")


def _doc_parameters(cls) -> dict[str, tuple[str, str]]:
    """{field: (type text, description)} from the class docstring's Parameters section."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    m = re.search(r"^Parameters\n-+\n(.*?)(?:\n\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    out: dict[str, tuple[str, str]] = {}
    if not m:
        return out
    names, typ, desc = None, "", []
    for line in m.group(1).splitlines() + [""]:
        head = re.match(r"^(\w[\w, ]*?)\s*:\s*(.*)$", line)
        if head or (line and not line.startswith(" ")) or not line.strip():
            if names:
                for n in names:
                    out[n] = (typ, " ".join(desc))
                names, desc = None, []
            if head:
                names = [n.strip() for n in head.group(1).split(",")]
                typ = head.group(2).strip()
        elif names:
            desc.append(line.strip())
    return out


def _unit(name: str, desc: str) -> str:
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    for group in re.findall(r"\(([^()]*)\)", desc):
        text = _RANGE.sub("", group).split(",")[0].strip(" ;")
        if text and len(text) <= 30 and not text[0].isdigit() and not _NOT_UNIT.search(text):
            return text
    return ""


def _range(typ: str, desc: str) -> str:
    choices = re.match(r"^\{(.*)\}$", typ)
    if choices:
        return "one of " + choices.group(1).replace('"', "")
    if typ.startswith("bool"):
        return "true or false"
    found = _RANGE.findall(desc)
    text = ", ".join(dict.fromkeys(r.strip() for r in found))
    if "None" in typ:
        text = (text + "; " if text else "") + "or none"
    return text or "any number"


def effect_parameters(cls) -> list[dict]:
    """Every parameter of an effect class: name, type, default, unit, range, description."""
    docs = _doc_parameters(cls)
    rows = []
    for f in dataclasses.fields(cls):
        typ, desc = docs.get(f.name, (str(f.type), ""))
        default = f.default if f.default is not dataclasses.MISSING else None
        rows.append({"name": f.name, "type": typ, "default": default, "unit": _unit(f.name, desc),
                     "range": _range(typ, desc), "description": desc})
    return rows


def summary(cls) -> str:
    """First sentence of an effect's docstring."""
    first = " ".join(inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0].split())
    return re.split(r"(?<!Fig)(?<=\.)\s+(?=[A-Z])", first.replace("``", ""), maxsplit=1)[0]


def parameter_names(cls) -> str:
    """``a (px), b (s), ...``: the valid parameters of one effect, for error messages."""
    return ", ".join(f"{p['name']} ({p['unit']})" if p["unit"] else p["name"] for p in effect_parameters(cls))


def catalogue(names=None) -> list[dict]:
    from vps_centroid.sim.effects import EFFECTS

    names = list(names or EFFECTS)
    bad = [n for n in names if n not in EFFECTS]
    if bad:
        raise CliError(f"unknown effect(s) {', '.join(bad)}; known: {', '.join(sorted(EFFECTS))}")
    return [{"name": n, "stage": EFFECTS[n].stage, "summary": summary(EFFECTS[n]),
             "parameters": effect_parameters(EFFECTS[n])} for n in names]


def _fmt_default(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def run(args) -> int:
    cat = catalogue(args.names)
    write_json(args.json, {"effects": cat})
    if args.json == "-":
        return 0
    lines = []
    for e in cat:
        lines.append(f"{e['name']}  [{e['stage']} stage]  {e['summary']}")
        w = max(len(p["name"]) for p in e["parameters"])
        u = max(len(p["unit"] or "-") for p in e["parameters"])
        for p in e["parameters"]:
            lines.append(f"  {p['name']:<{w}}  {p['unit'] or '-':<{u}}  {p['range']}; default "
                         f"{_fmt_default(p['default'])}")
        lines.append("")
    lines.append("columns: parameter, unit, allowed values, default")
    lines.append("use: vps_analysis simulate --effect NAME:param=value[,param=value] (NAME:off removes it)")
    print("\n".join(lines))
    return 0
