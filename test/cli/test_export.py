"""``vps_analysis export``: the recorded clouds and poses as CSV/Parquet, read back exactly;
re-extracted centroids against the simulator's truth; read_centroids on every message kind."""
import csv
import math

import numpy as np
import pytest

from vps_analysis.bag import BagWriter, pointcloud2, pose_stamped
from vps_analysis.cli import main
from vps_centroid.geometry import Pose
from vps_centroid.interfaces import read_centroids

T0 = 2_000_000_000
RNG = np.random.default_rng(7)


@pytest.fixture
def recording(tmp_path):
    """6 frames of 5 features with arbitrary float64 values (all 17 digits matter), a pose
    for every frame but the fourth, corrected coordinates unknown (NaN) in the second."""
    path = tmp_path / "rec.mcap"
    clouds = []
    with BagWriter(path) as bag:
        bag.add_topic("/centroids", "sensor_msgs/msg/PointCloud2")
        bag.add_topic("/pose", "geometry_msgs/msg/PoseStamped")
        for k in range(6):
            t = T0 + k * 66_666_667
            ids = np.array([0, 3, 4, 7, 35])
            xy = RNG.uniform(0, 640, (5, 2))
            area = RNG.uniform(600, 800, 5)
            xyc = np.full((5, 2), np.nan) if k == 1 else xy + RNG.normal(0, 0.01, (5, 2))
            bag.write("/centroids", t, pointcloud2(ids, xy, area, xyc, stamp_ns=t, frame_id="cam_optical"))
            pose = Pose.facing(0.5 + k * 1e-3, tilt_deg=k * 1.5)
            if k != 3:
                bag.write("/pose", t, pose_stamped(pose, t, "cam_optical"))
            clouds.append((t, ids, xy, area, xyc, None if k == 3 else pose))
    return path, clouds


def _check(rows, clouds):
    assert len(rows) == 30
    for k, (t, ids, xy, area, xyc, pose) in enumerate(clouds):
        mine = [r for r in rows if int(r["frame"]) == k]
        assert [int(r["id"]) for r in mine] == ids.tolist()
        assert {int(r["stamp_ns"]) for r in mine} == {t} and {r["frame_id"] for r in mine} == {"cam_optical"}
        assert all(math.isclose(float(r["time_s"]), (t - T0) * 1e-9, abs_tol=1e-15) for r in mine)
        np.testing.assert_array_equal([[float(r["x"]), float(r["y"])] for r in mine], xy)          # exact
        np.testing.assert_array_equal([float(r["area"]) for r in mine], area)
        np.testing.assert_array_equal([[float(r["x_corrected"] or "nan"), float(r["y_corrected"] or "nan")]
                                       for r in mine], xyc)
        q = [float(mine[0][c] if mine[0][c] != "" else "nan") for c in ("qx", "qy", "qz", "qw")]
        tz = float(mine[0]["tz"] or "nan")
        if pose is None:
            assert all(math.isnan(v) for v in q) and math.isnan(tz)
        else:
            np.testing.assert_array_equal(q, pose.quaternion)
            assert tz == pose.translation_m[2]


def test_csv_round_trips_with_the_recorded_clouds(recording, tmp_path):
    path, clouds = recording
    out = tmp_path / "c.csv"
    assert main(["export", str(path), "--format", "csv", "--out", str(out)]) == 0
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    _check(rows, clouds)


def test_parquet_round_trips_with_the_recorded_clouds(recording, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    path, clouds = recording
    out = tmp_path / "c.parquet"
    assert main(["export", str(path), "--format", "parquet", "--out", str(out)]) == 0
    t = pq.read_table(out)
    assert str(t.schema.field("x").type) == "double" and str(t.schema.field("id").type) == "uint32"
    cols = t.to_pydict()
    rows = [{k: ("" if isinstance(v, float) and v != v else v) for k, v in zip(cols, vals)}
            for vals in zip(*cols.values())]
    _check(rows, clouds)


def test_reextract_matches_the_simulator_truth(tmp_path, capsys):
    rec = tmp_path / "sim.mcap"
    assert main(["simulate", "--preset", "ideal", "--frames", "3", "--out", str(rec)]) == 0
    out = tmp_path / "sim.csv"
    assert main(["export", str(rec), "--out", str(out), "--estimator", "weighted"]) == 0   # no clouds: re-extracted
    assert "re-extracted from the images (weighted)" in capsys.readouterr().out
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 36
    from vps_analysis.bag import open_bag

    truth = {c.stamp_ns: c for c in open_bag(rec).centroids("/ground_truth/centroids")}
    worst = 0.0
    for r in rows:
        c = truth[int(r["stamp_ns"])]
        j = int(np.flatnonzero(c.ids == int(r["id"]))[0])
        worst = max(worst, abs(float(r["x"]) - c.xy[j, 0]), abs(float(r["y"]) - c.xy[j, 1]))
        assert float(r["qw"]) > 0.99                     # front-on: the identity rotation
    assert worst < 0.01, worst          # weighted centroids of the ideal preset: ~0.001 px (README table)


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["export", str(tmp_path / "missing.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ERROR: ") and "does not exist" in err[0]


def test_read_centroids_takes_a_message_or_its_fields(recording):
    from vps_analysis.bag import open_bag

    path, clouds = recording
    rec = next(iter(open_bag(path).messages(["/centroids"])))        # a decoded (mcap_ros2) message
    c = read_centroids(rec.msg)
    t, ids, xy, area, xyc, _ = clouds[0]
    assert c.stamp_ns == t and c.frame_id == "cam_optical" and c.ids.tolist() == ids.tolist()
    np.testing.assert_array_equal(c.xy, xy)
    m = rec.msg
    same = read_centroids(data=bytes(m.data), fields=m.fields, point_step=m.point_step, width=m.width)
    np.testing.assert_array_equal(same.xy, xy)
    with pytest.raises(ValueError, match="read_centroids needs"):
        read_centroids(data=b"")
