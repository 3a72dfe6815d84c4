"""The real photo sets in data/: robot_cal_tools' 10 x 10 grid with an origin dot on a dark
carpet (Apache-2.0), BoofCV's hexagonal grid (CC-BY-4.0) and BoofCV's fiducial movie, with
no option given; the wrong target file is refused in words."""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from vps_analysis.cli import main
from vps_centroid.calibrate import border_violations, calibrate
from vps_centroid.extract import extract
from vps_centroid.identify import identify
from vps_centroid.target import load_target

REPO = Path(__file__).resolve().parents[2]
RCT = REPO / "data" / "robot_cal_tools" / "test_set_10x10"
HEX = REPO / "data" / "boofcv" / "circle_hexagonal_calib"
MOVIE = REPO / "data" / "boofcv" / "fiducial_circle_regular" / "movie.mp4"
RCT_TARGET = REPO / "config" / "target_robot_cal_tools_10x10.yaml"
HEX_TARGET = REPO / "config" / "target_boofcv_hexagonal.yaml"


def rct_paths():
    paths = sorted(RCT.glob("images/*.png"), key=lambda p: int(p.stem))
    assert len(paths) == 15
    return paths


@pytest.fixture(scope="module")
def rct_images():
    return [cv2.imread(str(p)) for p in rct_paths()]


def test_robot_cal_tools_every_photo_gives_99_dots_and_the_origin_marker(rct_images):
    # before: the carpet set the levels (255 / 0): 51, 86, 99, 99, 87, 0, ... of 100
    target = load_target(RCT_TARGET)
    for img in rct_images:
        ident = identify(extract(img, polarity="dark"), target, image_size=(640, 480))
        assert ident and len(ident) == 99 and 90 not in ident.ids      # the origin dot is a marker
        assert ident.resolved_by in ("unique", "marker")


@pytest.mark.slow
def test_robot_cal_tools_calibration_matches_the_sets_own(rct_images):
    res = calibrate(rct_images, load_target(RCT_TARGET), names=[str(p) for p in rct_paths()])
    assert res and res.images_used == 15 and not res.warnings
    assert res.rms_px <= 0.20                                       # measured 0.188
    own = yaml.safe_load((RCT / "camera_intr_calibrated.yaml").read_text())["intrinsics"]
    assert abs(res.camera.fx / own["fx"] - 1) < 0.005              # measured -0.15 %
    assert abs(res.camera.fy / own["fy"] - 1) < 0.005              # measured -0.09 %


@pytest.mark.slow
def test_cropped_photo_is_placed_by_the_other_photos_calibration(rct_images):
    """Photo 0 cropped to x 350-515, y 100-330: columns 0-1 and the origin marker cut off by
    the left border, column 9 (x 483) 1.8 spacings (32 px) from the right border. Alone, the
    labelling is ambiguous: "columns 2-9" (the truth, from the whole photo) or "columns
    1-8", whose missing column 9 would sit 14 px inside the right border, within identify's
    one-spacing margin. The other 14 photos' calibration poses each placement and projects
    the circles it does not see: the wrong one predicts 10 circles fully inside the crop
    where none was found."""
    target = load_target(RCT_TARGET)
    whole = identify(extract(rct_images[0], polarity="dark"), target, image_size=(640, 480))
    cam = calibrate(rct_images[1:], target).camera
    x0, x1, y0, y1 = 350, 515, 100, 330
    crop = np.ascontiguousarray(rct_images[0][y0:y1, x0:x1])
    feats = extract(crop, polarity="dark")
    alone = identify(feats, target, image_size=(x1 - x0, y1 - y0))
    assert not alone and "ambiguous" in alone.reason and len(alone.alternatives) == 2
    k = cam.K.copy()
    k[0, 2] -= x0
    k[1, 2] -= y0
    got = {}
    for ids, fi in alone.alternatives:
        viol, rms = border_violations(target, ids, feats.xy[fi], k, cam.D, (x1 - x0, y1 - y0))
        right = np.max(np.abs(whole.xy_of(ids) - [x0, y0] - feats.xy[fi])) < 0.5   # same circles as the whole photo's
        got[bool(right)] = (viol, rms)
    assert set(got) == {True, False}
    assert got[True][0] == 0 and got[False][0] == 10                # measured: 0 and 10
    # a rigid shift in the target plane: the residual cannot tell them apart (0.153 px each)
    assert abs(got[True][1] - got[False][1]) < 0.01 * got[True][1] + 1e-6


@pytest.mark.slow
def test_boofcv_hexagonal_all_seven_photos_all_336_circles(tmp_path):
    paths = sorted(HEX.glob("image*.jpg"))
    out = tmp_path / "c.json"
    argv = ["calibrate", *map(str, paths), "--target", str(HEX_TARGET), "--out", str(tmp_path / "cam.yaml"),
            "--json", str(out), "--plots", str(tmp_path / "plots")]
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert data["images_used"] == 7 and [im["features"] for im in data["images"]] == [336] * 7
    assert data["rms_px"] <= 0.3                                    # measured 0.219
    assert (tmp_path / "cam.yaml").is_file()
    for name in ("coverage.png", "residuals.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 20_000


@pytest.mark.slow
def test_wrong_target_file_on_the_hexagonal_photos_is_refused(tmp_path, capsys):
    # before: "rms 5.9179 px, fx 3615 fy 154383 ... exit 0"
    wrong = tmp_path / "rect.yaml"
    wrong.write_text("rows: 24\ncols: 28\npitch: 0.012\nradius: 0.005\npolarity: dark\n")
    paths = sorted(HEX.glob("image*.jpg"))
    out = tmp_path / "c.json"
    argv = ["calibrate", *map(str, paths), "--target", str(wrong), "--out", str(tmp_path / "cam.yaml"),
            "--json", str(out)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "RMS 5.9 px" in err and "does not describe this target: rows, cols or grid type" in err
    assert not (tmp_path / "cam.yaml").exists() and json.loads(out.read_text())["refused"] is True


@pytest.mark.slow
def test_boofcv_movie_every_tenth_frame_identified():
    # the whole movie (630 frames) is measured by bench/bench_real.py; here 63 of them
    target = load_target(REPO / "config" / "target_boofcv_10x8.yaml")
    cap = cv2.VideoCapture(str(MOVIE))
    n, counts = 0, []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        if n % 10 == 0:
            ident = identify(extract(frame, polarity="dark"), target, image_size=(640, 480))
            assert ident, f"frame {n}: {ident.reason}"
            counts.append(len(ident))
        n += 1
    assert n == 630 and len(counts) == 63 and np.median(counts) == 80


def test_extract_command_on_robot_cal_tools_photo_5_needs_no_option(tmp_path):
    # before: 0 dots, "partial view is ambiguous ... give the image size" (no such option)
    out = tmp_path / "f.json"
    photo = RCT / "images" / "5.png"
    assert main(["extract", str(photo), "--target", str(RCT_TARGET), "--json", str(out)]) == 0
    feats = json.loads(out.read_text())["images"][0]["features"]
    ids = sorted(f["id"] for f in feats)
    assert len(ids) == 99 and 90 not in ids and ids == sorted(set(range(100)) - {90})
