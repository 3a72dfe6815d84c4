"""``vps_analysis batch`` on a LocalCluster of 2 workers against the in-process serial run, over
12 small simulated recordings, one of them corrupted."""
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from recordings import BAD, REPORT_OPTS, batch  # noqa: E402

from vps_analysis.batch import run_batch  # noqa: E402
from vps_analysis.batch.table import read_table  # noqa: E402
from vps_analysis.cli import main  # noqa: E402


def _results(out):
    recs = {}
    for p in sorted(Path(out, "results").glob("*/*.json")):
        r = json.loads(p.read_text())
        recs[(Path(r["url"]).name, r["analysis"])] = r
    return recs


def test_local_cluster_gives_the_serial_results_exactly(serial, local):
    (so, s), (lo, ls) = serial, local
    assert (s.recordings, s.done, s.failed) == (12, 11, 1)
    assert (ls.recordings, ls.done, ls.failed) == (12, 11, 1)
    rs, rl = _results(so), _results(lo)
    assert len(rs) == len(rl) == 12                      # the failed one is stored too (status failed)
    for k in rs:
        assert rl[k].get("result") == rs[k].get("result"), k     # bit-identical statistics
        assert rl[k]["sha256"] == rs[k]["sha256"] and rl[k]["options_key"] == rs[k]["options_key"]
    ts, tl = pq.read_table(so / "fleet.parquet"), pq.read_table(lo / "fleet.parquet")
    assert ts.equals(tl)
    # the work was spread over both worker processes
    assert len({r["pid"] for r in rl.values()}) == 2


def test_serial_run_is_the_report_command(recordings, serial, tmp_path):
    """The batch's numbers are the report command's summary.json, not a second implementation."""
    d, paths = recordings
    p = paths[0]
    assert main(["report", p, "--out", str(tmp_path / "rep"), *REPORT_OPTS.split()]) == 0
    ref = json.loads((tmp_path / "rep" / "summary.json").read_text())
    row = [r for r in read_table(serial[0] / "fleet.parquet") if r["path"] == p][0]
    assert row["std_x_px"] == ref["aggregate"]["std_x"]
    assert row["std_area_px2"] == ref["aggregate"]["std_area"]
    assert row["period_x_frames"] == ref["period_frames"]["x"]


def test_corrupted_recording_fails_alone_with_one_line(local):
    out, s = local
    (f,) = s.failures
    assert Path(f["url"]).name == BAD and f["analysis"] == "report"
    assert "\n" not in f["error"] and "damaged" in f["error"], f["error"]
    rows = {r["recording"]: r for r in read_table(out / "fleet.parquet")}
    assert len(rows) == 12
    assert rows[BAD]["report_status"] == "failed" and rows[BAD]["report_error"] == f["error"]
    assert rows[BAD]["std_x_px"] is None and rows[BAD]["sha256"]          # probed, not analysed
    assert all(r["report_status"] == "done" for n, r in rows.items() if n != BAD)


def test_identity_from_the_id_pattern(local):
    rows = read_table(local[0] / "fleet.parquet")
    assert sorted({r["camera_id"] for r in rows}) == ["cam0", "cam1", "cam2", "cam3"]
    assert {r["id_source"] for r in rows} == {"pattern"}
    assert sorted({str(r["date"]) for r in rows}) == ["2026-03-01", "2026-03-02", "2026-03-03"]


def test_growing_line_jitter_shows_in_std_x(local):
    """cam3's jitter grows 0.02 -> 0.14 px per line: its std x grows monotonically, and its
    last day stands out against the fleet."""
    rows = [r for r in read_table(local[0] / "fleet.parquet") if r["std_x_px"] is not None]
    cam3 = sorted((r["start_time"], r["std_x_px"]) for r in rows if r["camera_id"] == "cam3")
    assert np.all(np.diff([v for _, v in cam3]) > 0)
    others = [r["std_x_px"] for r in rows if r["camera_id"] != "cam3"]
    assert cam3[-1][1] > 2 * max(others)


def test_rerun_skips_finished_work_and_retries_the_failure(recordings, local):
    out, first = local
    table = pq.read_table(out / "fleet.parquet")
    before = {p: p.stat().st_mtime_ns for p in Path(out, "results").glob("*/*.json")}
    s = batch([str(recordings[0])], out, "synchronous")
    assert (s.skipped, s.done, s.failed) == (11, 0, 1)
    after = {p: p.stat().st_mtime_ns for p in Path(out, "results").glob("*/*.json")}
    changed = [p for p in before if after[p] != before[p]]
    assert len(changed) == 1                                # only the failed record was rewritten
    assert pq.read_table(out / "fleet.parquet").equals(table)


def test_changed_options_are_not_taken_as_finished(recordings, local, tmp_path):
    d, paths = recordings
    shutil.copytree(local[0] / "results", tmp_path / "results")
    s = run_batch(paths[:1], tmp_path, analyses=("report",), options={"report": REPORT_OPTS + " --alpha 0.01"},
                  scheduler="synchronous", report_pages=False, progress=False, log=lambda s: None, page=False)
    assert (s.skipped, s.done) == (0, 1)


def test_cli_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert main(["batch", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip().startswith("ERROR: no recording or directory")
    (tmp_path / "empty").mkdir()
    assert main(["batch", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "no recordings" in capsys.readouterr().err
    assert main(["batch", str(tmp_path), "--out", str(tmp_path / "o"), "--do", "report,fft"]) == 2
    assert "--do takes report, gap, pose" in capsys.readouterr().err
    assert main(["batch", str(tmp_path), "--out", str(tmp_path / "o"), "--gap-options", "--replicas x"]) == 2
    assert "options of gap" in capsys.readouterr().err
    assert main(["batch", str(tmp_path), "--out", str(tmp_path / "o"), "--scheduler", "mpi"]) == 2


def test_gap_and_pose_tasks_are_the_commands_functions(recordings, tmp_path):
    """One recording, gap (small: 3 replicas, 60 frames) and pose through the batch, against
    the library functions the gap and pose commands call, with the same options."""
    from vps_analysis.batch.results import compact_gap, compact_pose
    from vps_analysis.batch.tasks import analysis_namespace
    from vps_analysis.commands.gap import diagnose_recording
    from vps_analysis.commands.pose import poses_of_recording

    p = recordings[1][0]
    opts = {"gap": "--replicas 3 --max-frames 60", "pose": "--max-frames 60"}
    s = run_batch([p], tmp_path, analyses=("gap", "pose"), options=opts, scheduler="synchronous",
                  progress=False, log=lambda s: None, page=False)
    assert (s.done, s.failed) == (2, 0)
    (row,) = read_table(tmp_path / "fleet.parquet")
    out, _, _ = diagnose_recording(analysis_namespace("gap", opts["gap"], recording=p), progress=False)
    g = compact_gap(out)
    assert row["gap_verdict"] == g["verdict"] and row["gap"] == g["gap"] and row["gap_params"] == g["params"]
    assert row["gap_effects"] == g["effects"]
    pz = compact_pose(poses_of_recording(analysis_namespace("pose", opts["pose"], recording=p), progress=False))
    assert row["pose_with_pose"] == pz["pose_with_pose"] == 60
    assert row["pose_std_x_mm"] == pz["pose_std_x_mm"] and row["pose_mean_z_m"] == pytest.approx(0.5, rel=1e-3)


def test_fsspec_url_is_copied_to_a_local_file_and_gives_the_same_result(recordings, serial, tmp_path):
    """A non-local URL (fsspec's in-memory filesystem, standing in for s3://): hashed by streaming,
    copied to a worker-local temporary file, analysed; the same numbers as from the path."""
    import fsspec

    p = recordings[1][0]
    fs = fsspec.filesystem("memory")
    fs.pipe("/fleet/cam0/" + Path(p).name, Path(p).read_bytes())
    s = batch(["memory://fleet/"], tmp_path, "synchronous")
    assert (s.recordings, s.done, s.failed) == (1, 1, 0)
    (row,) = read_table(tmp_path / "fleet.parquet")
    assert row["path"] in ("memory:///fleet/cam0/" + Path(p).name, "memory://fleet/cam0/" + Path(p).name)
    ref = [r for r in read_table(serial[0] / "fleet.parquet") if r["path"] == p][0]
    assert row["sha256"] == ref["sha256"] and row["std_x_px"] == ref["std_x_px"]
    fs.rm("/fleet", recursive=True)


def test_every_task_runs_with_one_blas_thread():
    """Serial and Dask tasks alike: one BLAS thread (the nanny gives workers one; a serial run
    would otherwise use one per core and sum in another order), and the process's own setting
    is restored after the task."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from vps_centroid.blas import one_blas_thread

    def blas_threads():
        return {i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"}

    before = blas_threads()
    assert before, "numpy's BLAS not found by threadpoolctl"
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        with one_blas_thread():
            assert blas_threads() == {1}
        assert blas_threads() == {2}
    assert blas_threads() == before


def test_workers_run_without_the_profiler_and_with_glibcs_own_malloc_trim():
    """The LocalCluster's workers run without Dask's statistical profiler and without Dask's
    MALLOC_TRIM_THRESHOLD_=65536 (which turns off glibc's dynamic mmap threshold: +19 % CPU on a
    gap task, 1.0 M page faults against 28-70 k); config/dask_workers.yaml, for the `dask worker`
    processes of a user's own cluster, holds the same settings."""
    import os

    import dask
    import yaml

    from vps_analysis.batch.runner import WORKER_DASK_CONFIG, _connect

    def flat(d, prefix=""):
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
        return out

    shipped = yaml.safe_load((Path(__file__).parents[2] / "config" / "dask_workers.yaml").read_text())
    assert flat(shipped) == WORKER_DASK_CONFIG
    client, _, _, close = _connect("local", 1, "1GB", False)
    try:
        got = client.run(lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"),
                                  dask.config.get("distributed.worker.profile.enabled")))
    finally:
        close()
    assert list(got.values()) == [(None, False)]
