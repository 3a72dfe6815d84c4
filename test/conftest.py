"""Shared test helpers: paths of committed data, a ROS availability marker, and the
``VPS_CV_BASELINE=1`` switch.

``VPS_CV_BASELINE=1`` runs the whole session with OpenCV's optimised (SIMD/IPP) code paths
off (``cv2.setUseOptimized(False)``): the plain C++ kernels, as on a CPU without the
instruction sets this one has. The tolerances of the suite are derived from the arithmetic
(conditioning, solver stopping rules), so they must hold either way; run it with
``VPS_CV_BASELINE=1 make test``. ``OPENBLAS_NUM_THREADS`` (1, 2, ...) picks the BLAS
threading the same way, from the environment; ``OPENBLAS_CORETYPE`` is left as the
machine sets it.
"""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BOOFCV = REPO / "data" / "boofcv" / "circle_regular_calib"
BOOFCV_TARGET = REPO / "config" / "target_boofcv_10x8.yaml"


def pytest_configure(config):
    if os.environ.get("VPS_CV_BASELINE", "") not in ("", "0"):
        import cv2
        cv2.setUseOptimized(False)


def pytest_report_header(config):
    import cv2
    return (f"opencv {cv2.__version__}, optimized kernels {'on' if cv2.useOptimized() else 'off'} "
            f"(VPS_CV_BASELINE={os.environ.get('VPS_CV_BASELINE', '')!r}), "
            f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")


@pytest.fixture
def boofcv_target_path():
    return BOOFCV_TARGET


@pytest.fixture
def boofcv_images():
    paths = sorted(BOOFCV.glob("image*.jpg"))
    assert len(paths) == 6, f"expected the 6 BoofCV photos in {BOOFCV}"
    return paths
