"""Target files: the frame of DESIGN.md and clear errors."""
import numpy as np
import pytest

from vps_centroid.errors import TargetError
from vps_centroid.target import Target, load_target


def test_default_target_is_the_papers_6x6():
    t = load_target()
    assert (t.rows, t.cols, t.polarity) == (6, 6, "bright")
    pts = t.points()
    assert pts.shape == (36, 3)
    # origin at the grid centre, x along columns, ids row-major
    np.testing.assert_allclose(pts.mean(axis=0), 0, atol=1e-15)    # symmetric values: the mean is ~eps * pitch
    np.testing.assert_allclose(pts[1] - pts[0], [t.pitch_m, 0, 0])
    np.testing.assert_allclose(pts[6] - pts[0], [0, t.pitch_m, 0])


def test_boofcv_target_file(boofcv_target_path):
    t = load_target(boofcv_target_path)
    assert (t.rows, t.cols, t.radius_m, t.pitch_m, t.polarity) == (8, 10, 0.0075, 0.025, "dark")


@pytest.mark.parametrize("text, message", [
    ("rows: 6\ncols: 6\npitch: 0.02\nradius: 0\n", "radius must be a length > 0"),
    ("rows: 6\ncols: 6\npitch: 0.02\nradius: -0.01\n", "radius must be a length > 0"),
    ("rows: 6\ncols: 6\npitch: 0.02\n", "missing radius"),
    ("rows: 6\ncols: 6\npitch: 0.01\nradius: 0.006\n", "overlap"),
    ("rows: 0\ncols: 6\npitch: 0.02\nradius: 0.005\n", "rows must be"),
    ("rows: 6\ncols: 6\npitch: 0.02\nradius: 0.005\npolarity: grey\n", "polarity"),
    ("rows: [6\n", "not valid YAML"),
    ("rows: 6\ncols: 6\npitch: 0.02\nradius: 0.005\ncolour: red\n", "unknown key"),
])
def test_bad_target_files_are_refused_with_the_reason(tmp_path, text, message):
    p = tmp_path / "t.yaml"
    p.write_text(text)
    with pytest.raises(TargetError, match=message):
        load_target(p)


def test_missing_target_file(tmp_path):
    with pytest.raises(TargetError, match="cannot read target file"):
        load_target(tmp_path / "nope.yaml")


def test_target_error_is_a_value_error():
    with pytest.raises(ValueError):
        Target(2, 1, 0.02, 0.005)


# -- plausibility (issue 11, item 7) -------------------------------------------------------

def test_millimetres_written_as_metres_give_a_warning(tmp_path):
    from vps_centroid.target import ImplausibleTargetWarning
    t = tmp_path / "mm.yaml"
    t.write_text("rows: 6\ncols: 6\npitch: 30\nradius: 10\n")
    with pytest.warns(ImplausibleTargetWarning, match=r"pitch 30 m is over 1 m.*did you mean 0\.03 m"):
        target = load_target(t)
    assert target.pitch_m == 30                                   # still loaded: a warning, not an error


def test_nearly_touching_circles_give_a_warning_and_touching_ones_an_error(tmp_path):
    from vps_centroid.target import ImplausibleTargetWarning, plausibility_warnings
    near = tmp_path / "near.yaml"
    near.write_text("rows: 6\ncols: 6\npitch: 0.02\nradius: 0.0095\n")   # gap 0.001 m = 5 % of the pitch
    with pytest.warns(ImplausibleTargetWarning, match="nearly touch"):
        load_target(near)
    with pytest.raises(TargetError, match="overlap"):
        Target(6, 6, 0.02, 0.0101)                                # radius over half the pitch
    assert plausibility_warnings(load_target()) == []            # the packaged targets are plausible
def test_asymmetric_grid_is_opencvs_layout():
    # OpenCV: circle j of row i at ((2 j + i % 2) squareSize, i squareSize), ids i * cols + j
    t = Target(11, 4, 0.02, 0.005, grid="asymmetric")
    assert t.count == 44
    i, j = np.divmod(np.arange(44), 4)
    opencv = np.stack([(2 * j + i % 2) * 0.02, i * 0.02], axis=1)
    np.testing.assert_allclose(t.points()[:, :2] - t.points()[0, :2], opencv, atol=1e-15)
    np.testing.assert_allclose(t.points().mean(axis=0)[1], 0, atol=1e-15)
    assert t.neighbour_m == pytest.approx(0.02 * np.sqrt(2))


def test_hexagonal_grid_is_boofcvs_layout_with_rows_from_the_top():
    t = Target(24, 28, 1.2, 0.5, grid="hexagonal")
    assert t.count == 336                                  # BoofCV's 24 x 28 has 336 circles
    rc = t.grid_rc()
    # BoofCV's row b = 23 - r holds circles at columns b % 2, b % 2 + 2, ...
    assert np.all((23 - rc[:, 0] + rc[:, 1]) % 2 == 0)
    pts = t.points()
    np.testing.assert_allclose(pts.mean(axis=0), [0.0, 0.0, 0.0], atol=1e-12)
    d = np.linalg.norm(pts[:, None, :2] - pts[None, :, :2], axis=2) + np.eye(len(pts)) * 99
    np.testing.assert_allclose(d.min(axis=1), 1.2)         # six neighbours at shapeDistance
    assert np.sum(np.isclose(d[200], 1.2)) == 6


def test_markers_are_sites_but_not_features(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("rows: 10\ncols: 10\npitch: 0.0254\nradius: 0.00635\npolarity: dark\n"
                 "markers:\n  - {row: 9, col: 0, radius: 0.0127}\n")
    t = load_target(p)
    assert t.count == 100 and list(t.marker_ids) == [90] and len(t.feature_ids) == 99
    assert t.to_dict()["markers"] == [{"row": 9, "col": 0, "radius": 0.0127}]
    assert "grid" not in t.to_dict() and "markers" not in Target(6, 6, 0.02, 0.005).to_dict()
    np.testing.assert_allclose(t.radii_m()[90], [0.0127, 0.0])


@pytest.mark.parametrize("text, message", [
    ("grid: square\n", "grid must be one of"),
    ("grid: hexagonal\npitch: 0.01\n", "overlap"),
    ("markers: [{row: 0, col: 0}]\ngrid: hexagonal\n", "not a site"),
    ("markers: [{row: 9, col: 9}]\n", "not a site"),
    ("markers: [{row: 1, col: 1, radius: 0.02}]\n", "overlaps"),
    ("markers: [{row: 1, col: 1, inner_radius: 0.006}]\n", "inner_radius"),
    ("markers: [{row: 1}]\n", "needs row and col"),
    ("markers: [{row: 1, col: 1, colour: red}]\n", "unknown key"),
    ("markers: {row: 1, col: 1}\n", "must be a list"),
])
def test_bad_grid_and_marker_fields_are_refused(tmp_path, text, message):
    p = tmp_path / "t.yaml"
    base = {"rows": "6", "cols": "6", "pitch": "0.02", "radius": "0.005"}
    extra = dict(line.split(": ", 1) for line in text.strip().splitlines() if not line.startswith(" "))
    base.update(extra)
    p.write_text("".join(f"{k}: {v}\n" for k, v in base.items()))
    with pytest.raises(TargetError, match=message):
        load_target(p)


def test_shipped_target_files_load():
    from pathlib import Path
    cfg = Path(__file__).resolve().parents[2] / "config"
    assert load_target(cfg / "target_boofcv_hexagonal.yaml").count == 336
    rct = load_target(cfg / "target_robot_cal_tools_10x10.yaml")
    assert rct.id_of(9, 0) == 90 and rct.markers[0].radius_m == 0.0127
