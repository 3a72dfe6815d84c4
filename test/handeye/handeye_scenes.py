"""Known transforms and views of projected circle centres for the hand-eye tests."""
import math

import numpy as np

from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.handeye import inverse, view_from_points
from vps_centroid.pose import PoseOptions
from vps_centroid.sim.robot import viewing_poses
from vps_centroid.target import load_target

CAMERA = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)
X_TRUE = Pose(rotation_about((0.2, 0.3, 1.0), math.radians(80.0)), [0.03, -0.05, 0.12])
Y_TRUE = Pose(rotation_about((1.0, 0.0, 0.1), math.radians(170.0)), [0.7, 0.1, 0.05])
TARGET = load_target()


def robot_poses(cams, mount="wrist"):
    if mount == "wrist":
        return [Y_TRUE.compose(inverse(t)).compose(inverse(X_TRUE)) for t in cams]
    return [X_TRUE.compose(t).compose(inverse(Y_TRUE)) for t in cams]


def point_views(seed, n=12, sigma_px=0.0, mount="wrist"):
    """Views whose centroids are the exact projected centres plus Gaussian noise (no tilt
    bias, so tilt compensation is off)."""
    rng = np.random.default_rng(seed)
    cams = viewing_poses(n, rng)
    pts = TARGET.points()
    views = []
    for k, (t, b) in enumerate(zip(cams, robot_poses(cams, mount))):
        xy = CAMERA.project(t.apply(pts)) + rng.normal(0.0, sigma_px, (len(pts), 2))
        views.append(view_from_points(str(k), b, TARGET.ids, xy, TARGET, CAMERA, PoseOptions(compensate_tilt=False)))
    return views
