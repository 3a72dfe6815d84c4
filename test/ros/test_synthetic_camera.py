"""synthetic_camera: the simulator's frames with acquisition stamps, CameraInfo of the
camera model, parameters checked at start and at run time."""
import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from vps_centroid.errors import ParameterError  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.synthetic_camera import CAMERA_PARAMETERS, SyntheticCamera, simulator_from_values  # noqa: E402
from vps_centroid.sim import Scene, Simulator, preset_effects  # noqa: E402
from vps_centroid.sim.effects import LineJitter  # noqa: E402

pytestmark = pytest.mark.ros


def _run(context, params, until, timeout_s=20.0):
    cam = SyntheticCamera(context=context, parameter_overrides=list(params))
    sink = rclpy.create_node("sink", context=context)
    images, infos = [], []
    sink.create_subscription(Image, "camera/image_raw", images.append, 100)
    sink.create_subscription(CameraInfo, "camera/camera_info", infos.append, 100)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(cam)
    ex.add_node(sink)
    try:
        ok = spin_until(ex, lambda: until(cam, images), timeout_s)
    finally:
        ex.shutdown()
        cam.destroy_node()
        sink.destroy_node()
    return ok, cam, images, infos


def test_frames_are_the_simulators_with_acquisition_stamps_and_the_camera_model(mcontext):
    ok, cam, images, infos = _run(mcontext, [Parameter("preset", value="camera_sync"), Parameter("seed", value=3),
                                             Parameter("frames", value=4)],
                                  lambda c, im: len(im) >= 4)
    assert ok and cam.published == 4
    expect = [f.image for f in Simulator(Scene.stationary(radius_px=15.0), preset_effects("camera_sync"),
                                         seed=3).run(4)]
    got = [convert.gray_from_image_msg(m) for m in images]
    for g, e in zip(got, expect):
        np.testing.assert_array_equal(g, e)            # same simulator, same seed: same bytes
    stamps = [convert.stamp_ns(m) for m in images]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    info_stamps = [convert.stamp_ns(m) for m in infos]
    assert set(info_stamps) <= set(stamps) and len(info_stamps) >= 3     # same header as its image
    model = convert.camera_model_from_info(infos[-1])
    np.testing.assert_allclose(model.K, cam.simulator.scene.camera.K)
    assert images[0].header.frame_id == infos[0].header.frame_id == "camera"


def test_max_rate_with_a_pool_publishes_far_more_than_the_camera_rate(mcontext):
    ok, cam, images, _ = _run(mcontext, [Parameter("max_rate", value=True), Parameter("pool_frames", value=3),
                                         Parameter("fps", value=1.0), Parameter("frames", value=30)],
                              lambda c, im: c.published >= 30, timeout_s=20)
    assert ok and cam.published == 30                  # at 1 fps this would take 30 s


def test_a_run_time_pose_change_moves_the_target_and_a_bad_one_is_refused(mcontext):
    cam = SyntheticCamera(context=mcontext, parameter_overrides=[Parameter("frames", value=1)])
    try:
        before = next(cam.simulator.run(1)).centres_px
        (res,) = cam.set_parameters([Parameter("offset_px", value=[2.5, -1.0])])
        assert res.successful
        after = next(cam.simulator.run(1)).centres_px
        # an offset turned into metres and projected back: eps * f / Z terms, ~1e-12 px; 1e-6 is loose
        np.testing.assert_allclose(after - before, np.tile([2.5, -1.0], (36, 1)), atol=1e-6)
        sim = cam.simulator
        for param, value, expect in (("preset", "nope", "preset must be one of"),
                                     ("effects", ["warp:x=1"], "unknown effect 'warp'"),
                                     ("offset_px", [1.0], "offset_px must be two finite numbers"),
                                     ("target_file", "/no/such.yaml", "cannot read target file")):
            (res,) = cam.set_parameters([Parameter(param, value=value)])
            assert not res.successful and expect in res.reason, res.reason
            assert cam.simulator is sim
        assert list(cam.get_parameter("offset_px").value) == [2.5, -1.0]
    finally:
        cam.destroy_node()


def test_simulator_from_values_applies_effect_changes_like_simulate():
    values = {s.name: s.default for s in CAMERA_PARAMETERS}
    values.update(preset="camera_sync", effects=["line_jitter:sigma_px=0.07", "sync_wobble:off"])
    sim = simulator_from_values(values)
    names = [e.name for e in sim.effects]
    assert "sync_wobble" not in names and LineJitter(sigma_px=0.07) in sim.effects
    values.update(stage_step_mm=0.5, frames_per_step=2, stage_steps=3)
    poses = simulator_from_values(values).scene.poses
    assert len(poses) == 6
    # two steps of 0.5 mm added to 0.5 m: eps * 0.5 m = 1e-16 m each
    np.testing.assert_allclose(poses[2].translation_m - poses[0].translation_m, [5e-4, 0, 0], atol=1e-12)
    assert simulator_from_values(values).scene.blur_sigma_px == 0.0
    assert simulator_from_values(dict(values, blur_px=0.8)).scene.blur_sigma_px == 0.8
    with pytest.raises(ParameterError, match="offset_px"):
        simulator_from_values(dict(values, offset_px=[float("nan"), 0.0]))
