"""Must-show of issue 15: recorded VGA camera frames -> player -> centroid_node -> recorder,
three processes over DDS (LOCALHOST, a domain of their own, the package's Fast DDS
profile), reproduce the centroids that the same core code with the same estimator finds in
the recorded frames, to 1e-9 px, at 1x and at 4x; the player delivers every frame."""
import pytest

pytest.importorskip("rclpy")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_analysis.replay_demo import node_diagnostics, run_replay  # noqa: E402
from vps_centroid.extract import ExtractOptions, extract  # noqa: E402
from vps_centroid.pose import PoseTracker  # noqa: E402
from vps_centroid.target import load_target  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
BAG = Path(__file__).resolve().parents[2] / "bags" / "camera_sync.mcap"


def reference_centroids(bag: Path, estimator: str) -> dict:
    """{stamp_ns: (ids, xy)}: the node's processing of each recorded frame, offline (the core's
    extract and identification, the package's default target)."""
    target = load_target(None)
    tracker = PoseTracker(target, open_bag(bag).camera_info())
    out = {}
    for i, f in enumerate(open_bag(bag).images()):
        step = tracker.process(extract(f.image, ExtractOptions(estimator=estimator, polarity=target.polarity)),
                               stamp_s=i / 15)
        out[f.stamp_ns] = (np.asarray(step.identification.ids), np.asarray(step.identification.image_xy))
    return out


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_replay_reproduces_the_centroids_of_the_recorded_frames(tmp_path, rate):
    ref = reference_centroids(BAG, "binary")
    assert len(ref) == 15 and all(len(ids) == 36 for ids, _ in ref.values())
    res = run_replay(tmp_path, BAG, rate=rate, estimator="binary", startup_timeout_s=120.0, play_timeout_s=120.0)
    logs = {n: p.read_text()[-1500:] for n, p in res["logs"].items()}
    assert res["failed"] == [], logs
    clouds = list(open_bag(res["recording"]).centroids("/centroids"))
    assert clouds, logs
    worst = 0.0
    for c in clouds:
        ids, xy = ref[c.stamp_ns]                       # every replayed frame is a recorded one
        np.testing.assert_array_equal(np.asarray(c.ids), ids)
        worst = max(worst, float(np.max(np.abs(np.asarray(c.xy) - xy))))
    assert worst <= 1e-9, worst
    diag = node_diagnostics(res["recording"])
    # the player's part: every recorded frame reached the node, in order, none lost in DDS
    assert int(diag["frames_received"]) == 15 and diag["frames_missing_stamps"] == "0", diag
    assert int(diag["frames_processed"]) == len(clouds)
    # and the node's part: it processed every one (frame_queue 100), none dropped, at 1x and 4x
    assert diag["frames_dropped_node"] == "0" and len(clouds) == 15, diag
