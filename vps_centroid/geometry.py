"""Rigid poses: the target frame expressed in the camera's optical frame.

Camera optical frame: x right, y down, z forward. ``Pose.apply(p_target)`` gives
camera-frame coordinates ``R @ p + t`` (m). Quaternions are (qx, qy, qz, qw), as ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import ParameterError

__all__ = ["Pose", "rotation_about", "quaternion_from_matrix", "matrix_from_quaternion",
           "average_quaternions"]


def rotation_about(axis, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by ``angle_rad`` about ``axis`` (right-handed)."""
    a = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(a)
    if n == 0:
        raise ParameterError("rotation axis must be non-zero")
    r, _ = cv2.Rodrigues(a / n * float(angle_rad))
    return r


def quaternion_from_matrix(r: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion (qx, qy, qz, qw) with qw >= 0."""
    m = np.asarray(r, dtype=np.float64)
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m.reshape(3, 3).tolist()
    # Shepperd's method via the largest diagonal element (numerically stable); in Python
    # floats (a per-frame call: numpy's dispatch on nine numbers cost more than the
    # arithmetic), the same operations in the same order as the array form
    # (``_quaternion_from_matrix_np``, the reference in test_geometry); np.trace sums in order
    tr = (m00 + m11) + m22
    if not math.isfinite(tr):
        return _quaternion_from_matrix_np(m)
    i, best = 0, tr
    for j, v in ((1, m00), (2, m11), (3, m22)):      # np.argmax: the first of equal maxima
        if v > best:
            i, best = j, v
    if i == 0:
        s = math.sqrt(1.0 + tr) * 2
        q = [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s]
    elif i == 1:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = [0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    elif i == 2:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = [(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s]
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = [(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s]
    q = np.array(q)
    q /= math.sqrt(q.dot(q))                           # np.linalg.norm's own sum
    return q if q[3] >= 0 else -q


def _quaternion_from_matrix_np(m: np.ndarray) -> np.ndarray:
    """``quaternion_from_matrix`` as numpy arrays (non-finite input; the tests' reference)."""
    tr = np.trace(m)
    cands = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
    i = int(np.argmax(cands))
    if i == 0:
        s = np.sqrt(1.0 + tr) * 2
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif i == 1:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif i == 2:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def matrix_from_quaternion(q) -> np.ndarray:
    """(4,) (qx, qy, qz, qw) -> (3, 3) rotation."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def average_quaternions(qs: np.ndarray, weights=None) -> np.ndarray:
    """Mean rotation of (M, 4) quaternions: the principal eigenvector of sum w q q^T
    (Markley et al., J. Guidance 30(4), 2007), sign-invariant; returned with qw >= 0."""
    q = np.asarray(qs, dtype=np.float64).reshape(-1, 4)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=np.float64)
    a = (q * w[:, None]).T @ q
    vals, vecs = np.linalg.eigh(a)
    m = vecs[:, np.argmax(vals)]
    return m if m[3] >= 0 else -m


@dataclass(frozen=True)
class Pose:
    """The target frame in the camera optical frame.

    Attributes
    ----------
    rotation : (3, 3) float64
    translation_m : (3,) float64, m
    """

    rotation: np.ndarray
    translation_m: np.ndarray

    def __post_init__(self):
        r = np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)
        t = np.asarray(self.translation_m, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise ParameterError("pose must be finite")
        if abs(np.linalg.det(r) - 1.0) > 1e-6:
            raise ParameterError(f"pose rotation is not a rotation (det {np.linalg.det(r):.6g})")
        r.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation_m", t)

    @classmethod
    def from_rvec_tvec(cls, rvec, tvec) -> "Pose":
        r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))
        return cls(r, np.asarray(tvec, dtype=np.float64).reshape(3))

    @classmethod
    def from_quaternion(cls, q, translation_m) -> "Pose":
        return cls(matrix_from_quaternion(q), translation_m)

    @classmethod
    def facing(cls, distance_m: float, *, tilt_deg: float = 0.0, tilt_axis=(0.0, 1.0, 0.0),
               offset_m=(0.0, 0.0)) -> "Pose":
        """A target ``distance_m`` in front of the camera, front-on (row 0 at the top of the
        image), tilted by ``tilt_deg`` about ``tilt_axis`` of the target frame."""
        r = rotation_about(tilt_axis, np.deg2rad(tilt_deg)) if tilt_deg else np.eye(3)
        return cls(r, np.array([offset_m[0], offset_m[1], distance_m], dtype=np.float64))

    @property
    def rvec(self) -> np.ndarray:
        return cv2.Rodrigues(self.rotation)[0].reshape(3)

    @property
    def quaternion(self) -> np.ndarray:
        """(qx, qy, qz, qw)."""
        return quaternion_from_matrix(self.rotation)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) target-frame points (m) -> camera frame (m)."""
        return np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation_m

    def compose(self, other: "Pose") -> "Pose":
        """self * other (apply other first)."""
        return Pose(self.rotation @ other.rotation, self.rotation @ other.translation_m + self.translation_m)

    def angle_to(self, other: "Pose") -> float:
        """Rotation angle between two poses (rad)."""
        d = self.rotation.T @ other.rotation
        c = ((float(d[0, 0]) + float(d[1, 1])) + float(d[2, 2]) - 1) / 2     # np.trace's order
        return float(np.arccos(min(max(c, -1.0), 1.0) if c == c else c))    # np.clip; NaN stays NaN
