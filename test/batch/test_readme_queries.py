"""The README's DuckDB queries over the fleet table run, and say what they claim."""
import re
import sys
from pathlib import Path

import duckdb

sys.path.insert(0, str(Path(__file__).parent))
from recordings import BAD  # noqa: E402

from vps_analysis.batch.table import write_table  # noqa: E402

README = Path(__file__).resolve().parents[2] / "README.md"


def _queries() -> list[str]:
    text = README.read_text().split("## Fleet analysis")[1]
    return re.findall(r"```sql\n(.*?)```", text, flags=re.S)


def _run(sql: str, table: Path):
    return duckdb.sql(sql.replace("fleet_out/fleet.parquet", str(table))).fetchall()


def test_readme_has_the_three_queries():
    assert len(_queries()) == 3


def test_per_camera_and_failure_queries_on_the_local_batch(local):
    table = local[0] / "fleet.parquet"
    q1, _, q3 = _queries()
    rows = _run(q1, table)
    assert len(rows) == 12 and [r[0] for r in rows] == sorted(r[0] for r in rows)
    (fail,) = _run(q3, table)
    assert Path(fail[0]).name == BAD and "damaged" in fail[1] and fail[2] is None


def test_gap_params_query(tmp_path):
    """Two cameras' line_jitter fits on two days, one without: the map and list columns work."""
    urls, probes, records = [], {}, {}
    for cam, sig in (("cam0", (0.02, 0.021)), ("cam1", (0.03, 0.09))):
        for day, s in enumerate(sig):
            u = f"/f/{cam}/2026-03-0{day + 1}.mcap"
            urls.append(u)
            probes[u] = {"sha256": "0" * 64, "bytes": 1}
            records[(u, "gap")] = {"status": "done", "result": {
                "verdict": "explained", "effects": ["line_jitter"], "params": {"line_jitter.sigma_px": s},
                "gap": 3.0, "floor": 0.6, "gap_after": 0.7, "heldout_gap_before": 2.0, "heldout_gap_after": 0.8,
                "confounders": []}}
    u = "/f/cam2/2026-03-01.mcap"
    urls.append(u)
    records[(u, "gap")] = {"status": "done", "result": {
        "verdict": "no gap", "effects": [], "params": {}, "gap": 0.6, "floor": 0.6, "gap_after": 0.6,
        "heldout_gap_before": 0.6, "heldout_gap_after": 0.6, "confounders": []}}
    table = write_table(urls, probes, records, ("gap",), tmp_path / "fleet.parquet",
                        id_pattern=r"(?P<camera>cam\d)/(?P<start>[\d-]+)")
    assert _run(_queries()[1], table) == [("cam1", 0.03, 0.09), ("cam0", 0.02, 0.021)]
