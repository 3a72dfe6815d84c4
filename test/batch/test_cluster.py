"""A real Dask cluster on localhost: ``dask scheduler`` and two ``dask worker`` processes started
here, bound to 127.0.0.1 without dashboards, and ``vps_analysis batch --scheduler tcp://...``
gives the LocalCluster run's table. Every process is stopped (and checked stopped)."""
import json
import socket
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from recordings import BAD, PATTERN, REPORT_OPTS  # noqa: E402

DASK = str(Path(sys.executable).with_name("dask"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_workers(address: str, n: int, procs, timeout_s: float = 180.0) -> list[str]:
    """Worker addresses once ``n`` are registered (asked of the scheduler by a subprocess, so
    this test process opens no Dask client of its own)."""
    code = ("import sys; from distributed import Client\n"
            f"with Client({address!r}, timeout='60s') as c:\n"
            f"    c.wait_for_workers({n}, timeout={timeout_s})\n"
            "    print(' '.join(sorted(c.scheduler_info()['workers'])))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout_s + 60)
    dead = [p.args[1] for p in procs if p.poll() is not None]
    assert r.returncode == 0 and not dead, (dead, r.stderr[-2000:])
    return r.stdout.split()


@pytest.fixture
def cluster(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs, logs = [], []
    try:
        log = open(tmp_path / "scheduler.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT))
        for i in range(2):
            log = open(tmp_path / f"worker{i}.log", "w")
            logs.append(log)
            procs.append(subprocess.Popen([DASK, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                           "--no-nanny", "--no-dashboard", "--memory-limit", "2GB",
                                           "--name", f"w{i}", "--local-directory", str(tmp_path / f"w{i}")],
                                          stdout=log, stderr=subprocess.STDOUT))
        workers = _wait_for_workers(address, 2, procs)
        yield address, workers
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=30)
        for f in logs:
            f.close()
    assert all(p.returncode is not None for p in procs)


def test_cluster_on_localhost_gives_the_local_table(recordings, local, cluster, tmp_path):
    address, workers = cluster
    assert len(workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in workers)
    out = tmp_path / "tcp"
    r = subprocess.run([sys.executable, "-m", "vps_analysis", "batch", str(recordings[0]), "--do", "report",
                        "--report-options", REPORT_OPTS, "--no-report-pages", "--id-pattern", PATTERN,
                        "--scheduler", address, "--out", str(out), "--json", str(tmp_path / "s.json")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 1, r.stderr[-2000:]                 # 1: one recording failed
    s = json.loads((tmp_path / "s.json").read_text())
    assert (s["recordings"], s["done"], s["failed"]) == (12, 11, 1)
    assert f"FAILED {recordings[0] / BAD} (report): " in r.stdout
    assert f"cluster {address} (2 workers)" in r.stdout
    assert pq.read_table(out / "fleet.parquet").equals(pq.read_table(local[0] / "fleet.parquet"))
