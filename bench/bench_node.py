"""Benchmark: where centroid_node's frame handler spends its CPU beyond the core, in one process.

Builds a ``CentroidNode`` (no executor: frames are handed to ``_process`` directly, as
bench/bench_fuzz.py's node campaign does), feeds it simulated camera_sync frames of the 6 x 6
target (weighted estimator) at VGA and 1080p, and prints the CPU ms per frame of each stage:
the core (``FeatureTracker.update`` + ``PoseTracker.process``), the message conversions, the
publishers (no subscribers but the ones DDS finds), the centroid averager, the clock, the
other outputs; "node's own" is the handler's total minus the core, measured in the same run.
Also the per-call cost of ``_publish_diagnostics`` (the timer's thread, not the frame's) and of
``deserialize_message`` of one Image (what the executor pays per received frame).

    .venv/bin/python bench/bench_node.py [--frames 600] [--json FILE] [--listen pose,markers,target_transform]

``--listen``: subscribers in this process (never spun) to those outputs, so that the node builds
and sends them (pose, target_transform and markers are built only for a listener).
"""
import argparse
import collections
import functools
import json
import os
import sys
import time

LISTENABLE = ("centroids", "pose", "target_transform", "markers")


def measure(n_frames: int, log=print, listen=()) -> dict:
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image

    from vps_centroid.ros import centroid_node as cn
    from vps_centroid.ros import convert
    from vps_centroid.sim import Scene, Simulator
    from vps_centroid.sim.presets import preset_effects

    acc: dict = collections.defaultdict(float)

    def wrap(obj, attr, label):
        f = getattr(obj, attr)

        @functools.wraps(f)
        def timed(*a, **k):
            t = time.process_time()
            try:
                return f(*a, **k)
            finally:
                acc[label] += time.process_time() - t
        setattr(obj, attr, timed)

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    res = {}
    listener = None
    if listen:                       # subscribers (never spun) that make the outputs be built and sent
        from geometry_msgs.msg import PoseStamped, TransformStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray

        types = {"centroids": PointCloud2, "pose": PoseStamped, "target_transform": TransformStamped,
                 "markers": MarkerArray}
        listener = rclpy.create_node("bench_node_listener", context=ctx)
        for topic in listen:
            listener.create_subscription(types[topic], topic, lambda m: None,
                                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    try:
        for name, (h, w) in (("VGA", (480, 640)), ("1080p", (1080, 1920))):
            node = cn.CentroidNode(context=ctx)
            node.close()
            scene = Scene.stationary(radius_px=15.0 * h / 480, width=w, height=h)
            frames = [f.image for f in Simulator(scene, preset_effects("camera_sync"), seed=1).run(60)]
            node._on_camera_info(convert.camera_info_msg(scene.camera, 0, "camera"))
            msgs = [convert.image_msg_from_gray(im, 10 ** 9, "camera") for im in frames]
            end = time.monotonic() + 10
            while listen and time.monotonic() < end and not all(       # matched (DDS discovery)
                    getattr(node, f"pub_{t}", None) is None or getattr(node, f"pub_{t}").get_subscription_count()
                    for t in ("centroids", "pose")):
                time.sleep(0.05)
            for m in msgs[:10]:                       # warm-up: tables, caches
                node._process(m)
            acc.clear()
            wrap(cn.convert, "gray_from_image_msg", "convert.gray_from_image_msg")
            wrap(cn.convert, "pose_with_covariance_msg", "convert.pose_with_covariance_msg")
            wrap(node._features, "update", "core: FeatureTracker.update")
            wrap(node._tracker, "process", "core: PoseTracker.process")
            wrap(node._averager, "add", "averager.add")
            wrap(node.outputs, "publish", "outputs.publish (transform, TF, markers, overlay)")
            for f in ("centroids", "pose_stamped"):
                wrap(node._messages, f, f"FrameMessages.{f}")
            for f in ("markers", "transform_stamped"):
                wrap(node.outputs._messages, f, f"FrameMessages.{f} (outputs)")
            for p in ("pub_markers", "pub_transform"):
                wrap(getattr(node.outputs, p), "publish", f"outputs.{p}.publish")
            for p in ("pub_centroids", "pub_pose", "pub_pose_avg", "pub_centroids_avg"):
                wrap(getattr(node, p), "publish", p + ".publish")
            clock = node.get_clock()
            node.get_clock = lambda c=clock: c
            wrap(clock, "now", "get_clock().now()")
            for i in range(n_frames):
                m = msgs[i % len(msgs)]
                m.header.stamp = convert.time_msg(10 ** 9 + (i + 100) * 16_666_667)
                t = time.process_time()
                node._process(m)
                acc["_process total"] += time.process_time() - t
            rows = {k: v / n_frames * 1e3 for k, v in acc.items()}
            rows["node's own (total - core)"] = rows["_process total"] - rows["core: FeatureTracker.update"] - \
                rows["core: PoseTracker.process"]
            t = time.process_time()
            for _ in range(50):
                node._publish_diagnostics()
            rows["_publish_diagnostics, per call"] = (time.process_time() - t) / 50 * 1e3
            raw = serialize_message(msgs[0])
            t = time.process_time()
            for _ in range(100):
                deserialize_message(raw, Image)
            rows["deserialize_message(Image), per frame received"] = (time.process_time() - t) / 100 * 1e3
            node.destroy_node()
            # unwrap the module functions for the next size
            for fn in ("gray_from_image_msg", "pose_with_covariance_msg"):
                setattr(cn.convert, fn, getattr(cn.convert, fn).__wrapped__)
            log(f"{name} ({n_frames} frames; CPU ms per frame)")
            for k, v in sorted(rows.items(), key=lambda kv: -kv[1]):
                log(f"  {k:52s} {v:7.3f}")
            res[name] = rows
    finally:
        if listener is not None:
            listener.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600, help="frames per size (default 600)")
    ap.add_argument("--json", metavar="FILE", help="write the numbers to FILE")
    ap.add_argument("--listen", default="", metavar="TOPICS",
                    help=f"comma-separated outputs with a subscriber (in this process), of {','.join(LISTENABLE)}: "
                         "what building and sending them costs (default none: only what is always sent)")
    a = ap.parse_args(argv)
    if a.frames < 10:
        print("ERROR: --frames must be >= 10", file=sys.stderr)
        return 2
    listen = [t for t in a.listen.split(",") if t]
    bad = [t for t in listen if t not in LISTENABLE]
    if bad:
        print(f"ERROR: --listen {','.join(bad)}: not one of {','.join(LISTENABLE)}", file=sys.stderr)
        return 2
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; subscribers: {','.join(listen) or 'none'}")
    res = measure(a.frames, listen=listen)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
