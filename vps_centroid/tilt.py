"""Where a circle's image centroid lies relative to the image of its centre.

Two systematic offsets, both functions of the pose, both removed by
:func:`vps_centroid.pose.estimate_pose` (which iterates pose and correction):

**Tilt (perspective).** A circle of radius r on the target plane, centred at the
target point c, images through the plane-to-image homography
``H = K [r1 r2 (R c + t)]`` (target-plane coordinates relative to c) as the conic
``Q = H^-T diag(1, 1, -r^2) H^-1`` (ideal pinhole pixels of K). The image region is the
inside of that ellipse; an area-weighted centroid (the ``weighted`` estimator with
area-sampling optics, and the ``binary`` one up to its quantization error) estimates the
region's area centroid, which for an ellipse is its geometric centre
``x0 = -A^-1 b`` with ``Q = [[A, b], [b^T, c]]``. The circle's centre images at
``H (0, 0, 1)^T``. The tilt bias is ``x0 - H (0, 0, 1)^T``; it points away from the
vanishing line and grows as r^2 tan(tilt) / Z: about 0.07 px at 10 deg and 0.2 px at
45 deg for r = 20 px, f = 1000 px.

**Distortion of the blob.** The raw image of the circle is the ideal ellipse mapped
through the lens distortion d(.). Its area centroid is not d(x0): expanding d to
second order about x0 gives ``0.5 * d''[S] + J S grad(log det J)`` with S the ellipse's
second moments (r^2 / 4 for a disc), of order ``f k1 x r^2`` in normalised units
(about 0.04 px at the edge of a 640 x 480 image for k1 = -0.27 and r = 15 px). We do not
truncate the expansion: the centroid of the distorted region is computed exactly (to
O(n^-2)) from its boundary, the ideal ellipse sampled at ``n`` affinely equispaced points
(whose polygon centroid is exactly x0), each point distorted, and the centroid of the
distorted polygon taken by Green's theorem.

So, for a measured raw centroid m, the ideal pinhole projection of the circle's centre
(DESIGN.md ``x_corrected``) is ``undistort(m - b_dist) - b_tilt``.

References
----------
Seed paper section 2 items 2 and 3 (tilt and camera geometry as compensable errors;
its ref. 11 for the tilt analysis); R. Hartley and A. Zisserman, *Multiple View
Geometry*, 2nd ed., section 2.2.3 (conics) and 8.3; J. Heikkila, "Geometric camera
calibration using circular control points", IEEE PAMI 22(10), 2000 (the same
correction, used in calibration).
"""
from __future__ import annotations

import numpy as np

from .camera import CameraModel
from .geometry import Pose

__all__ = ["circle_homographies", "image_conics", "conic_centres", "tilt_bias_px", "ellipse_boundaries_px",
           "distort_ideal_px", "distortion_bias_px", "polygon_centroids"]


def circle_homographies(K: np.ndarray, pose: Pose, centres_m: np.ndarray) -> np.ndarray:
    """(N, 3, 3) homographies from each circle's local plane coordinates (m, origin at
    its centre, axes of the target frame) to ideal pixels: ``K [r1 r2 (R c + t)]``."""
    c = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    tc = pose.apply(c)                                        # (N, 3) circle centres, camera frame
    r = pose.rotation
    h = np.empty((len(c), 3, 3))
    h[:, :, 0] = r[:, 0]
    h[:, :, 1] = r[:, 1]
    h[:, :, 2] = tc
    return np.einsum("ij,njk->nik", np.asarray(K, dtype=np.float64), h)


def image_conics(K: np.ndarray, pose: Pose, centres_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(N, 3, 3) image conics ``Q = H^-T diag(1, 1, -r^2) H^-1`` (ideal pixels), each scaled
    by 1 / |Q[2, 2]|; homogeneous points x on the ellipse satisfy x^T Q x = 0."""
    h = circle_homographies(K, pose, centres_m)
    hinv = np.linalg.inv(h)
    c = np.diag([1.0, 1.0, -float(radius_m) ** 2])
    q = np.einsum("nji,jk,nkl->nil", hinv, c, hinv)
    return q / np.abs(q[:, 2:3, 2:3]).clip(1e-300)


def conic_centres(q: np.ndarray) -> np.ndarray:
    """(N, 2) centres ``-A^-1 b`` of conics (N, 3, 3)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 3, 3)
    return -np.linalg.solve(q[:, :2, :2], q[:, :2, 2:3])[:, :, 0]


def tilt_bias_px(camera: CameraModel, pose: Pose, centres_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(N, 2) ideal-image offset (px) of each circle's image centre (area centroid of its
    elliptical image) from the projection of the circle's centre.

    Parameters
    ----------
    camera : CameraModel (K is used; distortion is not part of this term)
    pose : Pose, target in the camera optical frame
    centres_m : (N, 3) float64, m, circle centres in the target frame
    radius_m : float, m

    References
    ----------
    Seed paper section 2 item 2; Hartley and Zisserman section 2.2.3.
    """
    h = circle_homographies(camera.K, pose, centres_m)
    # the conic's centre is its dual conic Q* = H diag(1, 1, -r^2)^-1 H^T applied to the line at
    # infinity (0, 0, 1): the same point as conic_centres(image_conics(...)), without inverses
    d = np.array([1.0, 1.0, -1.0 / float(radius_m) ** 2])
    x0 = np.einsum("nij,nj->ni", h, h[:, 2, :] * d)
    return x0[:, :2] / x0[:, 2:3] - h[:, :2, 2] / h[:, 2:3, 2]


def ellipse_boundaries_px(camera: CameraModel, pose: Pose, centres_m: np.ndarray, radius_m: float,
                          n: int = 128) -> np.ndarray:
    """(N, n, 2) ideal-pixel points on each circle's image ellipse, affinely equispaced (the
    image of a regular n-gon under the ellipse's affine map, so their polygon centroid is
    exactly the ellipse centre)."""
    q = image_conics(camera.K, pose, centres_m, radius_m)
    x0 = conic_centres(q)
    a = q[:, :2, :2]
    b = q[:, :2, 2]
    k = q[:, 2, 2] + np.einsum("ni,ni->n", b, np.linalg.solve(a, b[:, :, None])[:, :, 0] * -1)
    m = a / (-k)[:, None, None]                                  # (x - x0)^T M (x - x0) = 1
    lmat = np.linalg.cholesky(np.linalg.inv(m))                  # M^-1 = L L^T
    phi = 2 * np.pi * np.arange(n) / n
    u = np.stack([np.cos(phi), np.sin(phi)], axis=0)             # (2, n)
    return x0[:, None, :] + np.einsum("nij,jk->nki", lmat, u)


def distort_ideal_px(camera: CameraModel, ideal_px: np.ndarray) -> np.ndarray:
    """Ideal pinhole pixels (..., 2) -> raw (distorted) pixels, plumb_bob or rational_polynomial
    (OpenCV's models)."""
    p = np.asarray(ideal_px, dtype=np.float64)
    if not camera.has_distortion:
        return p.copy()
    k1, k2, p1, p2, k3 = camera.D[:5]
    x = (p[..., 0] - camera.cx) / camera.fx
    y = (p[..., 1] - camera.cy) / camera.fy
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
    if len(camera.D) >= 8:                         # rational_polynomial: k4, k5, k6 divide
        k4, k5, k6 = camera.D[5:8]
        radial = radial / (1 + k4 * r2 + k5 * r2 * r2 + k6 * r2 * r2 * r2)
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd * camera.fx + camera.cx, yd * camera.fy + camera.cy], axis=-1)


def polygon_centroids(poly: np.ndarray) -> np.ndarray:
    """(N, 2) area centroids of closed polygons (N, n, 2) (Green's theorem)."""
    x, y = poly[..., 0], poly[..., 1]
    xn, yn = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    cr = x * yn - xn * y
    a = cr.sum(axis=-1) / 2.0
    cx = ((x + xn) * cr).sum(axis=-1) / (6.0 * a)
    cy = ((y + yn) * cr).sum(axis=-1) / (6.0 * a)
    return np.stack([cx, cy], axis=-1)


def distortion_bias_px(camera: CameraModel, pose: Pose, centres_m: np.ndarray, radius_m: float,
                       n: int = 128) -> np.ndarray:
    """(N, 2) raw-image offset (px) of each circle's blob centroid from the distorted image
    of its ideal ellipse centre: ``centroid(d(ellipse)) - d(x0)``. Zeros without distortion.

    References
    ----------
    Seed paper section 2 item 3; Heikkila (2000), section III.
    """
    c = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    if not camera.has_distortion:
        return np.zeros((len(c), 2))
    bound = ellipse_boundaries_px(camera, pose, c, radius_m, n)
    x0 = bound.mean(axis=1)
    return polygon_centroids(distort_ideal_px(camera, bound)) - distort_ideal_px(camera, x0)
