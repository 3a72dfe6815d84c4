"""``vps_analysis simulate``: recordings that rosbags and mcap-ros2 open, with ground truth."""
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from vps_analysis.bag import TruncatedRecordingWarning, open_bag
from vps_analysis.cli import main
from vps_centroid.extract import extract

SMALL = ["--width", "200", "--height", "150", "--radius", "10"]


@pytest.fixture(scope="module")
def target_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("t") / "t.yaml"
    p.write_text("rows: 3\ncols: 3\npitch: 0.025\nradius: 0.0094\n")
    return p


def _sim(tmp_path, name, target_file, *extra):
    out = tmp_path / name
    rc = main(["simulate", "--frames", "12", "--target", str(target_file), *SMALL, "--out", str(out), *extra])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def bag(tmp_path_factory, target_file):
    return _sim(tmp_path_factory.mktemp("b"), "cam.mcap", target_file, "--preset", "camera_sync", "--seed", "4")


def _images(path):
    return [f.image for f in open_bag(path).images()]


def test_rosbags_opens_it_with_standard_schemas(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        conn = [c for c in reader.connections if c.topic == "/camera/image_raw"]
        first = next(reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conn))
    assert types == {"/camera/image_raw": "sensor_msgs/msg/Image", "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
                     "/ground_truth/centroids": "sensor_msgs/msg/PointCloud2",
                     "/ground_truth/pose": "geometry_msgs/msg/PoseStamped",
                     "/ground_truth/image_shift": "geometry_msgs/msg/Vector3Stamped",
                     "/ground_truth/config": "std_msgs/msg/String"}
    assert counts["/camera/image_raw"] == 12 and counts["/ground_truth/config"] == 1
    assert (first.width, first.height, first.encoding) == (200, 150, "mono8")


def test_mcap_ros2_support_decodes_it_and_the_summary_has_full_definitions(bag):
    from mcap_ros2.decoder import DecoderFactory

    with open(bag, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        msgs = [(c.topic, m) for _, c, _, m in reader.iter_decoded_messages()]
    assert summary.statistics.message_count == 12 * 5 + 1
    schemas = {s.name: s.data.decode() for s in summary.schemas.values()}
    assert "MSG: std_msgs/Header" in schemas["sensor_msgs/msg/Image"]
    assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
    cfg = json.loads(next(m.data for t, m in msgs if t == "/ground_truth/config"))
    assert cfg["preset"] == "camera_sync" and cfg["seed"] == 4
    assert [e["name"] for e in cfg["effects"]] == ["gray_noise", "line_jitter", "sync_wobble", "vibration"]


def test_ground_truth_matches_what_the_images_show(bag):
    reader = open_bag(bag)
    truth = list(reader.centroids("/ground_truth/centroids"))
    frames = list(reader.images())
    assert len(truth) == len(frames) == 12
    assert np.array_equal(truth[0].ids, np.arange(9))
    np.testing.assert_allclose(truth[0].area, np.pi * 10.0 ** 2, rtol=1e-3)
    np.testing.assert_allclose(truth[0].xy_corrected, truth[0].xy, atol=1e-9)     # no distortion: eps*|x| << 1e-9
    feats = extract(frames[0].image, estimator="weighted")
    d = np.linalg.norm(feats.xy[:, None] - truth[0].xy[None], axis=2).min(axis=1)
    assert len(feats) == 9 and d.max() < 0.1                                          # jitter + wobble
    assert reader.camera_info().fx == pytest.approx(10.0 * 0.5 / 0.0094)


def test_same_seed_same_bytes_other_seed_differs(tmp_path, target_file, bag):
    again = _sim(tmp_path, "cam.mcap", target_file, "--preset", "camera_sync", "--seed", "4")   # same file name
    other = _sim(tmp_path, "other.mcap", target_file, "--preset", "camera_sync", "--seed", "5")
    a, b, c = _images(bag), _images(again), _images(other)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b))
    assert not any(np.array_equal(x, z) for x, z in zip(a, c))
    assert Path(bag).read_bytes() == Path(again).read_bytes()                  # the whole file, too


def test_a_copy_cut_at_60_percent_still_yields_its_first_frames(tmp_path, target_file):
    bag = tmp_path / "long.mcap"
    assert main(["simulate", "--frames", "120", "--target", str(target_file), *SMALL, "--preset", "board_sync",
                 "--out", str(bag)]) == 0                                   # 3.6 MB raw: several chunks
    data = Path(bag).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.6 * len(data))])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = _images(cut)
    assert any(w.category is TruncatedRecordingWarning for w in caught)
    full = _images(bag)
    assert 1 <= len(frames) < 120
    assert all(np.array_equal(f, g) for f, g in zip(frames, full))


def test_effect_options_change_add_and_remove(tmp_path, target_file):
    out = _sim(tmp_path, "e.mcap", target_file, "--preset", "camera_sync", "--effect", "line_jitter:sigma_px=0.2",
               "--effect", "sync_wobble:off", "--effect", "dropout:offset_y_px=-2,start_s=0,duration_s=100",
               "--json", str(tmp_path / "s.json"))
    summary = json.loads((tmp_path / "s.json").read_text())
    names = [e["name"] for e in summary["effects"]]
    assert names == ["gray_noise", "line_jitter", "vibration", "dropout"]
    assert summary["effects"][1]["sigma_px"] == 0.2
    shifts = [r.msg.vector.y for r in open_bag(out).messages(["/ground_truth/image_shift"])]
    vib = 6 * 0.008
    assert all(-2 - vib <= s <= -2 + vib for s in shifts)


def test_blur_option_spreads_the_edges_and_keeps_the_centres(tmp_path, target_file):
    sharp = _images(_sim(tmp_path, "s.mcap", target_file, "--frames", "1"))[0]
    blurred = _images(_sim(tmp_path, "b.mcap", target_file, "--frames", "1", "--blur-px", "1.0"))[0]
    levels = (sharp.min(), sharp.max())
    # pixels strictly between the plate and circle levels: the edge band
    band = [int(((im > levels[0] + 5) & (im < levels[1] - 5)).sum()) for im in (sharp, blurred)]
    assert band[1] > 2.0 * band[0]
    a, b = extract(sharp, estimator="weighted"), extract(blurred, estimator="weighted")
    assert len(a.xy) == len(b.xy) == 9
    order = [np.lexsort((f.xy[:, 0], np.round(f.xy[:, 1]))) for f in (a, b)]
    assert np.abs(a.xy[order[0]] - b.xy[order[1]]).max() < 0.01     # symmetric PSF: centres stay


@pytest.mark.parametrize("args, match", [
    (["--preset", "vhs"], "unknown preset 'vhs'"),
    (["--effect", "jitter:sigma_px=1"], "unknown effect 'jitter'"),
    (["--effect", "gray_noise:sigma_gray=-1"], "gray_noise.sigma_gray must be >= 0"),
    (["--effect", "sync_wobble:period_s=0"], "sync_wobble.period_s must be > 0"),
    (["--radius", "40"], "target does not fit in the image"),
    (["--frames", "0"], "--frames must be >= 1"),
    (["--blur-px", "-1"], "blur_sigma_px must be in [0, 5] px, got -1.0"),
])
def test_bad_parameters_give_one_error_line(tmp_path, target_file, capsys, args, match):
    base = ["simulate", "--frames", "2", "--target", str(target_file), *SMALL, "--out", str(tmp_path / "x.mcap")]
    rc = main(base + args)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("ERROR: ") and match in err[0]


@pytest.mark.parametrize("preset", ["ideal", "camera_sync"])
def test_the_committed_bags_come_back_from_their_command(tmp_path, preset):
    """bags/README.md's command writes the committed recording again, record for record; the one
    difference is the data section's CRC, which the writer fills in since after they were made."""
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    committed = Path(__file__).parents[2] / "bags" / f"{preset}.mcap"
    again = tmp_path / f"{preset}.mcap"
    assert main(["simulate", "--preset", preset, "--frames", "15", "--seed", "1", "--out", str(again)]) == 0

    def records(p):
        with open(p, "rb") as f:
            return [r for r in StreamReader(f, skip_magic=False).records if not isinstance(r, DataEnd)]

    old, new = records(committed), records(again)
    assert len(old) == len(new) > 80 and all(a == b for a, b in zip(old, new))
    assert committed.stat().st_size == again.stat().st_size
