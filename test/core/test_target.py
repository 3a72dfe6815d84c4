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
