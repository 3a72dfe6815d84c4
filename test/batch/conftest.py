"""Shared fixtures of the batch tests: 12 small recordings (one corrupted), their serial and
LocalCluster batches (module-independent, so the cluster test compares with the same run)."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from recordings import BAD, N_CAM, N_DAY, batch, corrupt, make_recording  # noqa: E402


def _jitter(cam, day):
    return 0.02 + 0.06 * day if cam == 3 else 0.02


@pytest.fixture(scope="session")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("recs")
    paths = []
    for cam in range(N_CAM):
        for day in range(N_DAY):
            p = d / f"cam{cam}_2026-03-0{day + 1}.mcap"
            make_recording(p, frames=90, seed=100 * cam + day,
                           effects=[f"line_jitter:sigma_px={_jitter(cam, day)}"])
            paths.append(str(p))
    corrupt(d / BAD)
    return d, paths


@pytest.fixture(scope="session")
def serial(recordings, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return out, batch([str(recordings[0])], out, "synchronous")


@pytest.fixture(scope="session")
def local(recordings, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return out, batch([str(recordings[0])], out, "local", workers=2)


