"""Shared test helpers: paths of committed data, a ROS availability marker."""
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BOOFCV = REPO / "data" / "boofcv" / "circle_regular_calib"
BOOFCV_TARGET = REPO / "config" / "target_boofcv_10x8.yaml"


@pytest.fixture
def boofcv_target_path():
    return BOOFCV_TARGET


@pytest.fixture
def boofcv_images():
    paths = sorted(BOOFCV.glob("image*.jpg"))
    assert len(paths) == 6, f"expected the 6 BoofCV photos in {BOOFCV}"
    return paths
