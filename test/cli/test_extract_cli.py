"""``vps_analysis extract`` on the real BoofCV photos and on bad input."""
import json

import pytest

from vps_analysis.cli import main


@pytest.mark.parametrize("with_target", [False, True])
def test_real_photos_give_exactly_80_circles_each(tmp_path, boofcv_images, boofcv_target_path, with_target):
    out = tmp_path / "f.json"
    argv = ["extract", *map(str, boofcv_images), "--json", str(out)]
    argv += ["--target", str(boofcv_target_path)] if with_target else ["--polarity", "dark"]
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert [len(img["features"]) for img in data["images"]] == [80] * 6
    feat = data["images"][0]["features"][0]
    assert {"x", "y", "area", "bbox", "mean_intensity"} <= set(feat)
    if with_target and "id" in feat:
        ids = sorted(f["id"] for f in data["images"][0]["features"])
        assert ids == list(range(80))


def test_overlay_images_are_written(tmp_path, boofcv_images):
    assert main(["extract", str(boofcv_images[0]), "--polarity", "dark", "--overlay", str(tmp_path)]) == 0
    assert (tmp_path / "image00000_overlay.png").stat().st_size > 50_000


def test_missing_and_unreadable_files(tmp_path, capsys):
    assert main(["extract", str(tmp_path / "nope.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    assert main(["extract", str(bad)]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_bad_target_file_is_one_line(tmp_path, boofcv_images, capsys):
    t = tmp_path / "t.yaml"
    t.write_text("rows: 8\ncols: 10\npitch: 0.025\nradius: 0\n")
    assert main(["extract", str(boofcv_images[0]), "--target", str(t)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ERROR:") and "radius" in err and "\n" not in err


def test_few_features_are_printed_as_a_table(tmp_path, capsys):
    import cv2
    import numpy as np

    from vps_centroid.sim.render import render_discs
    truth = np.array([[40.3, 30.7], [100.6, 31.2], [41.1, 90.4], [99.8, 89.9]])
    img = render_discs((128, 144), truth, 10.0, foreground=220, background=30)
    path = tmp_path / "four.png"
    cv2.imwrite(str(path), img)
    assert main(["extract", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(": 4 features") and lines[1].split() == ["id", "x", "(px)", "y", "(px)", "area",
                                                                      "(px^2)"]
    rows = np.array([[float(v) for v in ln.split()] for ln in lines[2:6]])
    assert list(rows[:, 0]) == [0, 1, 2, 3]
    order = [int(np.argmin(np.linalg.norm(truth - r[1:3], axis=1))) for r in rows]
    assert sorted(order) == [0, 1, 2, 3]
    np.testing.assert_allclose(rows[:, 1:3], truth[order], atol=0.01)      # weighted: < 0.01 px here
    np.testing.assert_allclose(rows[:, 3], np.pi * 100, rtol=0.05)


def test_dark_circles_without_polarity_get_a_hint(boofcv_images, capsys):
    assert main(["extract", str(boofcv_images[0])]) == 0
    cap = capsys.readouterr()
    bright = 0 if ": 0 features" in cap.out else 1                 # the plate: one bright blob, or none
    assert bright == 0 or ": 1 features" in cap.out
    assert "hint:" in cap.err and f"--polarity dark finds 80 features (bright: {bright})" in cap.err
    assert main(["extract", str(boofcv_images[0]), "--polarity", "dark"]) == 0
    cap = capsys.readouterr()
    assert ": 80 features" in cap.out and "not listed" in cap.out and "hint" not in cap.err
