"""``vps_analysis effects``: every effect's parameters with units and ranges, read from the
effect classes; the documented ranges are the ones their validation enforces; and a bad
``simulate --effect`` parameter names the valid ones in one line."""
import dataclasses
import json
import re

import pytest

from vps_analysis.cli import main
from vps_analysis.commands.effects import _doc_parameters, catalogue, effect_parameters
from vps_centroid.errors import ParameterError
from vps_centroid.sim.effects import EFFECTS

#: other fields set while one is probed, where the classes check fields against each other
#: (lowpass needs exactly one of its two; a sweep's high end must not be below its low end)
VALID_BASE = {("lowpass", "cutoff_hz"): {}, ("lowpass", "cable_length_m"): {"cutoff_hz": None},
              ("lowpass", None): {"cutoff_hz": 1.0e6}, ("coherent_noise", "sweep_high_hz"): {"sweep_low_hz": 1e-12}}


def test_effects_lists_every_field_of_every_effect_with_unit_and_range(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["effects", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())["effects"]
    assert [e["name"] for e in data] == list(EFFECTS)
    for e in data:
        fields = [f.name for f in dataclasses.fields(EFFECTS[e["name"]])]
        assert [p["name"] for p in e["parameters"]] == fields          # one source of truth
        documented = _doc_parameters(EFFECTS[e["name"]])
        for p in e["parameters"]:
            assert p["name"] in documented, f"{e['name']}.{p['name']} has no docstring entry"
            assert re.search(rf"^  {p['name']}\s", text, re.M)
    jit = {p["name"]: p for p in next(e for e in data if e["name"] == "line_jitter")["parameters"]}
    assert (jit["sigma_px"]["unit"], jit["sigma_px"]["range"], jit["sigma_px"]["default"]) == ("px", ">= 0", 0.05)
    assert jit["line_correlation"]["range"] == "in [0, 1)"
    cn = {p["name"]: p for p in next(e for e in data if e["name"] == "coherent_noise")["parameters"]}
    assert cn["amplitude_mv"]["unit"] == "mV" and cn["waveform"]["range"] == "one of square, sawtooth_sweep"


def _probe(bound: str):
    """(a value the documented range allows, one it forbids) for '>= 0', '> 0', 'in [0, 1)' ..."""
    m = re.fullmatch(r"in ([\[(])\s*(-?[\d.e+-]+),\s*(-?[\d.e+-]+)\s*([\])])", bound)
    if m:
        lo, hi = float(m.group(2)), float(m.group(3))
        inside = lo if m.group(1) == "[" else (hi if m.group(4) == "]" else 0.5 * (lo + hi))
        return inside, (lo - 1e-9 if m.group(1) == "[" else lo)
    op, v = re.fullmatch(r"([<>]=?)\s*(-?[\d.e+-]+)", bound).groups()
    v = float(v)
    return {">=": (v, v - 1e-9), ">": (v + 1e-9, v), "<=": (v, v + 1e-9), "<": (v - 1e-9, v)}[op]


@pytest.mark.parametrize("name", list(EFFECTS))
def test_documented_ranges_are_the_validated_ones(name):
    cls = EFFECTS[name]
    for p in effect_parameters(cls):
        base = VALID_BASE.get((name, p["name"]), VALID_BASE.get((name, None), {}))
        if not p["type"].startswith(("float", "int")) or p["range"].startswith(("one of", "true")):
            continue
        bounds = [b.strip() for b in p["range"].split(";")[0].split(",") if b.strip()] \
            if not p["range"].startswith("in ") else [p["range"].split(";")[0]]
        if bounds == ["any number"] or bounds == ["or none"]:
            for v in (-1.0e6, 1.0e6):                         # really unbounded
                cls(**{**base, p["name"]: v})
            continue
        for b in bounds:
            ok, bad = _probe(b)
            cls(**{**base, p["name"]: ok})
            with pytest.raises(ParameterError, match=p["name"]):
                cls(**{**base, p["name"]: bad})


def test_catalogue_of_one_effect_and_unknown_names():
    assert [e["name"] for e in catalogue(["dropout"])] == ["dropout"]
    assert main(["effects", "nope"]) == 2


def test_bad_effect_parameter_names_the_valid_ones_in_one_line(tmp_path, capsys):
    rc = main(["simulate", "--frames", "2", "--out", str(tmp_path / "x.mcap"), "--effect", "sync_wobble:foo=1"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith("ERROR: effect sync_wobble has no parameter foo; its parameters: amplitude_x_px (px), ")
    assert "period_s (s)" in err and "unexpected keyword" not in err
    # an effect the preset does not have goes through the same check
    assert main(["simulate", "--frames", "2", "--out", str(tmp_path / "y.mcap"), "--effect", "gain:volts=1"]) == 2
    assert "gain has no parameter volts; its parameters: amplitude_vpp (V peak-to-peak)" in capsys.readouterr().err
