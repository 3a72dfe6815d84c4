"""The fleet table: one row per recording, in Parquet (pyarrow), with a fixed schema.

Columns (units in the names; null where an analysis was not run or failed):

identity     ``path``, ``recording`` (file name), ``sha256``, ``bytes``, ``camera_id``, ``robot_id``,
             ``id_source`` (``pattern`` | ``metadata`` | ``path``), ``start_time`` (UTC),
             ``date`` (UTC day of ``start_time``), ``duration_s``
status       ``<analysis>_status`` (``done`` | ``failed`` | null: not asked), ``<analysis>_error``
report       ``n_frames``, ``rate_hz``, ``dropped_frames``, ``std_x_px``, ``std_y_px``,
             ``std_area_px2``, ``block_std_x_px`` (at ``block_M``), ``period_x_frames``,
             ``period_y_frames``, ``period_x_s``, ``period_y_s``, ``allan_slope_x``,
             ``allan_slope_y``, ``dropouts``, ``gray_noise_levels``, ``features``,
             ``report_page`` (relative to the output directory)
gap          ``gap_verdict``, ``gap_effects`` (list), ``gap_params`` (map ``effect.param`` ->
             value), ``gap``, ``gap_floor``, ``gap_after``, ``gap_heldout_before``,
             ``gap_heldout_after``, ``gap_confounders`` (list)
pose         ``pose_frames``, ``pose_with_pose``, ``pose_blocks``, ``pose_mean_{x,y,z}_m``,
             ``pose_std_{x,y,z}_mm``, ``pose_reported_std_{x,y,z}_mm``, ``pose_reproj_rms_px``

Identity: with ``--id-pattern``, its named groups ``camera``, ``robot`` and ``start`` (an ISO
date or date-time, UTC unless it says) searched in the path; otherwise ``camera_id``/``robot_id``
of the recording's rosbag2 ``custom_data`` (``ros2 bag record --custom-data camera_id=...``);
otherwise the file name without extension. The start time is the pattern's ``start``, else the
recording's rosbag2 starting time.
"""
from __future__ import annotations

import datetime as dt
import re
from pathlib import Path

__all__ = ["SCHEMA_FIELDS", "identity", "rows", "write_table", "read_table"]

_F, _I, _S = "float64", "int64", "string"
_REPORT = [("n_frames", _I), ("rate_hz", _F), ("dropped_frames", _I), ("std_x_px", _F), ("std_y_px", _F),
           ("std_area_px2", _F), ("block_std_x_px", _F), ("block_M", _I), ("period_x_frames", _F),
           ("period_y_frames", _F), ("period_x_s", _F), ("period_y_s", _F), ("allan_slope_x", _F),
           ("allan_slope_y", _F), ("dropouts", _I), ("gray_noise_levels", _F), ("features", _I),
           ("report_page", _S)]
_GAP = [("gap_verdict", _S), ("gap_effects", "list"), ("gap_params", "map"), ("gap", _F), ("gap_floor", _F),
        ("gap_after", _F), ("gap_heldout_before", _F), ("gap_heldout_after", _F), ("gap_confounders", "list")]
_POSE = ([("pose_frames", _I), ("pose_with_pose", _I), ("pose_blocks", _I)]
         + [(f"pose_{k}_{a}_{u}", _F) for k, u in (("mean", "m"), ("std", "mm"), ("reported_std", "mm"))
            for a in "xyz"] + [("pose_reproj_rms_px", _F)])
_ID = [("path", _S), ("recording", _S), ("sha256", _S), ("bytes", _I), ("camera_id", _S), ("robot_id", _S),
       ("id_source", _S), ("start_time", "time"), ("date", "date"), ("duration_s", _F)]
_STATUS = [(f"{a}_{k}", _S) for a in ("report", "gap", "pose") for k in ("status", "error")]
#: (name, kind) of every column, in order
SCHEMA_FIELDS = _ID + _STATUS + _REPORT + _GAP + _POSE


def _schema():
    import pyarrow as pa

    kinds = {_F: pa.float64(), _I: pa.int64(), _S: pa.string(), "list": pa.list_(pa.string()),
             "map": pa.map_(pa.string(), pa.float64()), "time": pa.timestamp("us", tz="UTC"), "date": pa.date32()}
    return pa.schema([(n, kinds[k]) for n, k in SCHEMA_FIELDS])


def _parse_start(text: str) -> dt.datetime:
    t = dt.datetime.fromisoformat(text.replace("_", "T")) if "T" in text or "_" in text or ":" in text \
        else dt.datetime.combine(dt.date.fromisoformat(text), dt.time())
    return t if t.tzinfo else t.replace(tzinfo=dt.timezone.utc)


def identity(url: str, probe: dict, id_pattern: str | None = None) -> dict:
    """camera_id, robot_id, id_source, start_time, date, duration_s of one recording (rules in
    the module docstring)."""
    groups = {}
    if id_pattern:
        m = re.search(id_pattern, str(url))
        groups = {k: v for k, v in (m.groupdict() if m else {}).items() if v}
    cd = probe.get("custom_data") or {}
    camera, robot = groups.get("camera"), groups.get("robot")
    source = "pattern" if (camera or robot) else None
    if not (camera or robot) and (cd.get("camera_id") or cd.get("robot_id")):
        camera, robot, source = cd.get("camera_id"), cd.get("robot_id"), "metadata"
    if not (camera or robot):
        name = Path(str(url).rstrip("/")).name
        camera, source = name[: -len(".mcap")] if name.endswith(".mcap") else name, "path"
    start = None
    if groups.get("start"):
        start = _parse_start(groups["start"])
    elif probe.get("start_ns"):
        start = dt.datetime.fromtimestamp(probe["start_ns"] / 1e9, tz=dt.timezone.utc)
    dur = probe.get("duration_ns")
    return {"camera_id": camera or robot, "robot_id": robot, "id_source": source, "start_time": start,
            "date": start.date() if start else None, "duration_s": dur / 1e9 if dur is not None else None}


def rows(urls, probes: dict, records: dict, analyses, *, id_pattern=None, store=None, keys=None) -> list[dict]:
    """One dict per recording (``records[(url, analysis)]`` as the runner keeps them)."""
    out = []
    for u in urls:
        p = probes.get(u) or {}
        r = {n: None for n, _ in SCHEMA_FIELDS}
        r.update(path=str(u), recording=Path(str(u).rstrip("/")).name, sha256=p.get("sha256"), bytes=p.get("bytes"))
        r.update(identity(u, p, id_pattern))
        for a in analyses:
            rec = records.get((u, a)) or {}
            r[f"{a}_status"] = rec.get("status")
            r[f"{a}_error"] = rec.get("error")
            res = rec.get("result") if rec.get("status") == "done" else None
            if not res:
                continue
            if a == "report":
                r.update({k: res.get(k) for k, _ in _REPORT if k in res})
                if store is not None and keys and rec.get("files") and "report.html" in rec["files"]:
                    d = store.files_dir(rec["sha256"], a, keys[a])
                    r["report_page"] = str((d / "report.html").relative_to(store.root))
            elif a == "gap":
                r.update(gap_verdict=res["verdict"], gap_effects=list(res["effects"]),
                         gap_params=sorted(res["params"].items()), gap=res["gap"], gap_floor=res["floor"],
                         gap_after=res["gap_after"], gap_heldout_before=res["heldout_gap_before"],
                         gap_heldout_after=res["heldout_gap_after"], gap_confounders=list(res["confounders"]))
            else:
                r.update({k: res.get(k) for k, _ in _POSE if k in res})
        out.append(r)
    return out


def write_table(urls, probes, records, analyses, path, **kw) -> Path:
    """Write :func:`rows` as one Parquet file (atomically: a temporary name, then a rename)."""
    import os

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows(urls, probes, records, analyses, **kw), schema=_schema())
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def read_table(path) -> list[dict]:
    """The table's rows as dicts (``gap_params`` as a dict)."""
    import pyarrow.parquet as pq

    out = pq.read_table(path).to_pylist()
    for r in out:
        r["gap_params"] = dict(r["gap_params"]) if r["gap_params"] else {}
    return out
