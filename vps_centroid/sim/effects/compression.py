"""``compression``: JPEG as a compressed image transport delivers frames (see
:class:`Compression`) and ``GAP``."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from ...errors import ParameterError
from ._base import Effect, GapModel, check

__all__ = ["Compression"]


@dataclass(frozen=True)
class Compression(Effect):
    """Each quantized frame encoded as JPEG at ``quality`` and decoded again, with OpenCV
    (``cv2.imencode('.jpg', img, [IMWRITE_JPEG_QUALITY, q])``, then ``cv2.imdecode``): what
    ``image_transport``'s ``compressed`` plugin delivers. Acts in the ``image`` stage, after
    quantization (the camera's own output). 8-bit frames only (JPEG is 8-bit).

    Moves: the gray-level noise (8x8 blocks quantize it away at low quality and add block
    edges), the edge profile of each circle (ringing), and so centroids by up to a few
    hundredths of a pixel at q < 50, differently for each circle's phase against the 8x8 grid.

    Parameters
    ----------
    quality : int
        JPEG quality, a whole number in [1, 100].
    """

    name: ClassVar[str] = "compression"
    stage: ClassVar[str] = "image"
    quality: float = 80

    def __post_init__(self):
        check("compression.quality", self.quality, lo=1, hi=100, integer=True)

    def apply_image(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if img.dtype != np.uint8:
            raise ParameterError(f"compression needs 8-bit frames (JPEG), got {img.dtype}")
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(self.quality)])
        if not ok:                                   # pragma: no cover - OpenCV always encodes uint8
            raise ParameterError("compression: OpenCV could not encode the frame")
        return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


EFFECT = Compression
GAP = GapModel(kind="none", not_fitted="not fitted by this version (JPEG's 8x8 block quantization has no proxy "
                                       "yet)")
