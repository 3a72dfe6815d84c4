"""draw_overlay: circles centred on the centroids (sub-pixel), the pose axes where the camera
projects them, the input frame untouched."""
import numpy as np
import pytest

from vps_centroid.errors import InvalidImageError
from vps_centroid.geometry import Pose
from vps_centroid.overlay import AXIS_BGR, CIRCLE_BGR, axis_endpoints_px, draw_overlay
from vps_centroid.sim.scene import camera_for_radius
from vps_centroid.target import load_target


@pytest.mark.parametrize("cx, cy", [(40.0, 30.0), (40.25, 30.75)])
def test_circle_is_drawn_around_the_centroid(cx, cy):
    gray = np.zeros((60, 80), np.uint8)
    out = draw_overlay(gray, [7], [[cx, cy]], radius_px=10.0, label_ids=False)
    assert out.shape == (60, 80, 3) and out.dtype == np.uint8 and not gray.any()
    green = (out[:, :, 1] > 100) & (out[:, :, 2] < 50)
    ys, xs = np.nonzero(green)
    r = np.hypot(xs - cx, ys - cy)
    # an anti-aliased 1 px ring: every lit pixel within 1.5 px of the 10 px circle, none at the centre
    assert len(xs) > 40 and np.all(np.abs(r - 10.0) < 1.5)
    # centred to sub-pixel: the ring's green-weighted centroid sits on the centroid (OpenCV draws at
    # 1/16 px; the anti-aliasing weights follow the sub-pixel circle)
    w = out[:, :, 1].astype(float)
    yy, xx = np.mgrid[:60, :80]
    assert abs((w * xx).sum() / w.sum() - cx) < 0.1 and abs((w * yy).sum() / w.sum() - cy) < 0.1
    assert tuple(CIRCLE_BGR) == (0, 255, 0)


def test_pose_axes_start_at_the_projected_origin_in_rviz_colours():
    target = load_target(None)
    cam = camera_for_radius(15.0, target, width=640, height=480, distance_m=0.5)
    pose = Pose.facing(0.5)
    gray = np.full((480, 640), 20, np.uint16) * 257
    out = draw_overlay(gray, [], np.zeros((0, 2)), camera=cam, pose=pose, axis_length_m=0.05)
    ends = axis_endpoints_px(cam, pose, 0.05)
    np.testing.assert_allclose(ends[0], [cam.cx, cam.cy], atol=1e-9)     # front-on: origin on the axis
    assert ends[1][0] > ends[0][0] + 50 and abs(ends[1][1] - ends[0][1]) < 1e-6   # x to the right
    assert ends[2][1] > ends[0][1] + 50                                       # y down
    for k in (0, 1):                           # the x and y axes' midpoints carry their colours
        mid = np.round((ends[0] + ends[k + 1]) / 2).astype(int)
        assert tuple(out[mid[1], mid[0]]) == AXIS_BGR[k]
    assert tuple(out[5, 5]) == (20, 20, 20)                                  # mono16 shown by its high byte


def test_rejects_what_is_not_a_frame():
    with pytest.raises(InvalidImageError, match=r"shape \(4, 4, 3\)"):
        draw_overlay(np.zeros((4, 4, 3), np.uint8), [], np.zeros((0, 2)))
