"""Node ``centroid_node``: circle centroids, target pose and block averages from a camera.

``ros2 run vps_centroid centroid_node --ros-args -r camera/image_raw:=/my_cam/image_raw
-p block_size:=50 --params-file config/centroid_node.yaml``

Subscribes ``camera/image_raw`` (sensor_msgs/Image: mono8, mono16, rgb8, bgr8), or with
``image_transport:=compressed`` ``camera/image_raw/compressed`` (sensor_msgs/CompressedImage,
jpeg or png, decoded by OpenCV), and
``camera/camera_info`` (the latest valid one is used; no exact sync). Publishes, with
reliable depth-10 QoS (DESIGN.md):

``centroids``           PointCloud2 (id, x, y, area, x_corrected, y_corrected), header of the image
``pose``                PoseStamped, every frame with a pose (target in the camera optical frame;
                        built only while subscribed)
``pose_averaged``       PoseWithCovarianceStamped every ``block_size`` frames with a pose; covariance
                        of the mean from the block's own scatter with an effective sample size
                        (:mod:`vps_centroid.averaging`); stamp = mean acquisition time of the block
``centroids_averaged``  PointCloud2 + (n, std_x, std_y) every ``block_size`` identified frames;
                        the block restarts when the target moves (pose or centroids)
``/diagnostics``        DiagnosticArray: rate, latency, features, frames dropped (superseded in the
                        node and missing from the stamps), rejected input and reasons for no pose,
                        and where the time goes (``*_ms_total``, below)

Frames are never queued without bound: the node's input thread takes the images and
CameraInfos itself (a wait set of those two subscriptions only: the executor spins the timer and
the services). With ``frame_queue`` 1 (the default: only the latest frame) and
``inline_processing`` (default true) the input thread processes each frame itself, and a frame
that arrives meanwhile waits in the image subscription's reader (``image_depth`` deep; a newer
one replaces it there, so with depth 1 a frame superseded while the node was busy is counted
from the gap in the header stamps, ``frames_missing_stamps``, not in ``frames_dropped_node``;
with more, the waiting ones but the newest are taken, counted there and skipped). With
``frame_queue`` N > 1 (a replay; or 1 with ``inline_processing`` false) the input thread keeps
the latest N frames for a worker thread that processes them in order; a frame pushed out before
it was processed is counted in ``frames_dropped_node``. Frames lost
before they reached the node (DDS, the driver) are counted from gaps in the header stamps
(``frames_missing_stamps``); ``frames_dropped`` is the sum. Bad input (an image the
package cannot read, a degenerate CameraInfo, an image without circles) is rejected with its
reason, counted and reported; the node keeps running.

Where a frame's time goes (:class:`_Stages`), summed since start in ms, in /diagnostics:
``take`` (taking the image and its CameraInfo), ``handoff`` (queue to worker; 0 with
``frame_queue`` 1), ``convert`` (message -> array), ``process`` (the core), ``publish`` (the
outputs), each as wall time (``take_ms_total``, ...) and the thread's CPU time
(``take_cpu_ms_total``, ...); ``images_taken`` and ``take_age_ms_total`` (the images' age when
taken, from their stamps on the system clock). ``bench/bench_latency.py`` prints them per frame.

The processing is the core's (one implementation, live and offline): ``extract`` (tracked between
full searches: :class:`vps_centroid.track.FeatureTracker`, ``full_search_every``) ->
:class:`vps_centroid.pose.PoseTracker` (identify, pose with tilt/distortion compensation,
block averaging). Parameters: :data:`vps_centroid.ros.params.CENTROID_PARAMETERS`.
"""
from __future__ import annotations

import collections
import contextlib
import threading
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from vps_centroid.errors import VpsError
from vps_centroid.image import image_from_compressed
from vps_centroid.interfaces import DiagnosticStatusSpec
from vps_centroid.pose import PoseTracker
from vps_centroid.streams import AveragedCentroids, CentroidAverager, StampGapCounter
from vps_centroid.track import FeatureTracker, TrackOptions

from . import convert
from .memory import fix_mmap_threshold, release_free_memory
from .outputs import OUTPUT_PARAMETERS, NodeOutputs
from .params import CENTROID_PARAMETERS, CentroidConfig, centroid_config_from_values, declare_all, values_of
from .spin import spin_node

__all__ = ["CentroidNode", "CentroidAverager", "AveragedCentroids", "StampGapCounter", "main",
           "OUTPUT_QOS", "image_qos"]

#: DESIGN.md: outputs are reliable, depth 10 (both kinds of subscriber match)
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
DIAG_NAME = "vps_centroid: centroid_node"


def image_qos(reliability: str, depth: int) -> QoSProfile:
    """Subscription QoS of the image topics: KEEP_LAST ``depth``, best effort or reliable."""
    rel = ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth), reliability=rel)


class _Stats:
    """Counters and windows for /diagnostics (written by the worker and callbacks)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.received = 0
        self.processed = 0
        self.superseded = 0
        self.gaps = StampGapCounter()
        self.rejected_images = 0
        self.last_image_error = ""
        self.rejected_info = 0
        self.last_info_error = ""
        self.over_budget = 0
        self.worst_processing_ms = 0.0
        self.poses = 0
        self.no_pose = 0
        self.no_pose_reasons: collections.Counter = collections.Counter()
        self.last_no_pose = ""
        self.last_features = 0
        self.last_identified = 0
        self.last_extract_reason = ""
        self.last_ok = False
        self.averaged_poses = 0
        self.averaged_centroids = 0
        self.block_restarts = 0
        self.latency_ms = collections.deque(maxlen=300)
        self.processing_ms = collections.deque(maxlen=300)
        self.done_times = collections.deque(maxlen=300)


_TAKE_WAIT_NS = 100_000_000      # the input thread looks at ``close()`` at least this often (0.1 s)


class _Stages:
    """Where a frame's time goes, summed since start (s): per stage the wall-clock time and the
    CPU time of the thread that ran it (``time.thread_time``; wall - CPU = waiting for the GIL or
    for a core). ``take`` (the input thread: the take of the image and its CameraInfo, and the
    hand-over to the queue), ``handoff`` (wall only: from the queue to the worker), ``convert``
    (message -> array), ``process`` (the core: track/extract, identify, pose), ``publish``
    (building and publishing the outputs); ``age`` (wall only): the image's age (now - its header
    stamp, on the system clock) when the input thread took it. Each stage is written by one
    thread; /diagnostics reads them (``*_ms_total``)."""

    NAMES = ("take", "handoff", "convert", "process", "publish")

    def __init__(self):
        self.wall = dict.fromkeys(self.NAMES, 0.0)
        self.cpu = dict.fromkeys(self.NAMES, 0.0)
        self.age = 0.0
        self.taken = 0                 # images taken by the input thread

    def values(self) -> tuple:
        out = [("images_taken", str(self.taken)), ("take_age_ms_total", f"{self.age * 1e3:.1f}")]
        for name in self.NAMES:
            out.append((f"{name}_ms_total", f"{self.wall[name] * 1e3:.1f}"))
            if name != "handoff":
                out.append((f"{name}_cpu_ms_total", f"{self.cpu[name] * 1e3:.1f}"))
        return tuple(out)


def _name_native_thread(name: str) -> None:
    """Give the calling thread its name in the OS too (``top -H``, /proc/PID/task/*/comm; Linux,
    15 characters); elsewhere nothing."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(15, name[:15].encode(), 0, 0, 0)     # PR_SET_NAME
    except (OSError, AttributeError):
        pass


class _TakenByTheNode(CallbackGroup):
    """The callback group of the node's input subscriptions and their QoS event handlers: no
    executor waits on or runs them; the node's input thread does (:meth:`CentroidNode._take`)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


# ---- the node --------------------------------------------------------------------------
class CentroidNode(Node):
    """See the module docstring. ``close()`` (or ``destroy_node()``) stops the worker and the input thread."""

    def __init__(self, **kwargs):
        super().__init__("centroid_node", **kwargs)
        declare_all(self, CENTROID_PARAMETERS)
        self._config: CentroidConfig = centroid_config_from_values(values_of(self, CENTROID_PARAMETERS))
        self.stats = _Stats()
        self.stages = _Stages()
        self._camera = None
        self._info_key = None
        self._tracker: PoseTracker | None = None
        self._tracker_config = None
        self._averager: CentroidAverager | None = None
        self._base_ns: int | None = None
        self._cv = threading.Condition()
        p = self.get_parameter
        self._pending: collections.deque = collections.deque(maxlen=int(p("frame_queue").value))
        # frame_queue 1: the input thread processes each frame itself (no hand-off to a worker)
        self._inline = self._pending.maxlen == 1 and bool(p("inline_processing").value)
        self._drain = int(p("image_depth").value) > 1     # inline: take every waiting image, keep the last
        self._latest = None
        self._stop = False
        fix_mmap_threshold()                  # the C heap stays flat under odd input sizes (memory.py)
        if int(p("opencv_threads").value) > 0:
            import cv2

            cv2.setNumThreads(int(p("opencv_threads").value))     # process-wide: the node owns its process
        qos = image_qos(p("image_reliability").value, p("image_depth").value)
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
        from sensor_msgs.msg import PointCloud2

        self.pub_centroids = self.create_publisher(PointCloud2, "centroids", OUTPUT_QOS)
        self.pub_pose = self.create_publisher(PoseStamped, "pose", OUTPUT_QOS)
        self.pub_pose_avg = self.create_publisher(PoseWithCovarianceStamped, "pose_averaged", OUTPUT_QOS)
        self.pub_centroids_avg = self.create_publisher(PointCloud2, "centroids_averaged", OUTPUT_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", OUTPUT_QOS)
        self.outputs = NodeOutputs(self)     # ~/overlay, markers, target_transform (+ TF)
        self._messages = convert.FrameMessages()   # centroids and pose, refilled each frame
        taken = _TakenByTheNode()             # the input subscriptions: no executor runs them (_take)
        self._info_sub = self.create_subscription(CameraInfo, "camera/camera_info", self._on_camera_info,
                                                  image_qos(p("image_reliability").value, 1),
                                                  callback_group=taken)
        self._compressed = p("image_transport").value == "compressed"
        if self._compressed:
            from sensor_msgs.msg import CompressedImage

            self._image_sub = self.create_subscription(CompressedImage, "camera/image_raw/compressed",
                                                       self._on_image, qos, callback_group=taken)
        else:
            self._image_sub = self.create_subscription(Image, "camera/image_raw", self._on_image, qos,
                                                       callback_group=taken)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diag_period_s = float(p("diagnostics_period_s").value)
        self._diag_last = (time.monotonic(), 0)
        self.create_timer(self._diag_period_s, self._publish_diagnostics)
        self._tracker_for(self._config)       # built now: its imports and tables off the first frame
        self._worker = None
        if not self._inline:
            self._worker = threading.Thread(target=self._work, name="centroid_node_worker", daemon=True)
            self._worker.start()
        self._taker = threading.Thread(target=self._take, name="centroid_node_input", daemon=True)
        self._taker.start()
        self.get_logger().info(
            f"centroid_node: {self._config.extract.estimator} centroids of a {self._config.target.rows} x "
            f"{self._config.target.cols} target, blocks of {self._config.block_size}, image QoS "
            f"{p('image_reliability').value} depth {p('image_depth').value}")

    # ---- parameters ---------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        try:
            cfg = centroid_config_from_values(values_of(self, CENTROID_PARAMETERS, params), previous=self._config)
        except (VpsError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._config = cfg          # picked up by the worker at its next frame
        self.outputs.reload(params)
        return SetParametersResult(successful=True)

    @property
    def config(self) -> CentroidConfig:
        return self._config

    # ---- callbacks: message -> array -> core -> message ----------------------------------
    def _on_camera_info(self, msg) -> None:
        key = (msg.width, msg.height, tuple(msg.k), tuple(msg.d), tuple(msg.p), msg.distortion_model)
        if key == self._info_key:
            return
        self._info_key = key
        try:
            camera = convert.camera_model_from_info(msg)
        except (VpsError, ValueError, TypeError) as exc:
            self._camera = None
            with self.stats.lock:
                self.stats.rejected_info += 1
                self.stats.last_info_error = f"CameraInfo rejected: {exc}"
            return
        self._camera = camera
        with self.stats.lock:
            self.stats.last_info_error = ""

    def _on_image(self, msg) -> None:
        stamp = convert.stamp_ns(msg)
        with self.stats.lock:
            self.stats.received += 1
            self.stats.gaps.add(stamp)
            if self._inline:
                self.stats.superseded += self._latest is not None    # drained from a deeper reader
        if self._inline:
            self._latest = msg             # processed by the input thread after this take (_take)
            return
        with self._cv:
            if len(self._pending) == self._pending.maxlen:
                with self.stats.lock:
                    self.stats.superseded += 1          # the oldest waiting frame is pushed out
            self._pending.append((msg, time.perf_counter()))
            self._cv.notify()

    def _take(self) -> None:
        """The input thread: wait on the camera_info and image subscriptions (and their QoS
        events: the incompatible-QoS warning) alone, take what is ready and hand it to the
        callbacks above. On rclpy's executor each message cost 2 rebuilds in Python of a wait
        set of every entity of the node (7 services, the timer, 22 QoS event handlers; the
        second one a wake-up by the reader's events with nothing to take): about 1 ms of CPU
        per message, two messages a frame (image, CameraInfo)."""
        _name_native_thread("vps_input")
        subs = (self._info_sub, self._image_sub)
        callbacks = (self._on_camera_info, self._on_image)
        events = [h for sub in subs for h in sub.event_handlers]
        stages = self.stages
        try:
            wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, len(events), self.context.handle)
        except Exception:  # noqa: BLE001 - the context is gone (shut down while starting)
            return
        while not self._stop:
            try:
                with contextlib.ExitStack() as held:      # none destroyed while waited on
                    for entity in (self.context.handle, *(sub.handle for sub in subs), *events):
                        held.enter_context(entity)
                    wait_set.clear_entities()
                    for sub in subs:
                        wait_set.add_subscription(sub.handle)
                    for handler in events:
                        handler.add_to_wait_set(wait_set)
                    wait_set.wait(_TAKE_WAIT_NS)        # the GIL is released while waiting
                    t0, c0 = time.perf_counter(), time.thread_time()
                    ready = wait_set.get_ready_entities("subscription")
                    taken = [sub.handle.take_message(sub.msg_type, sub.raw) if sub.handle.pointer in ready
                             else None for sub in subs]
                    more = []                            # inline, image_depth > 1: the reader's backlog
                    while self._drain and self._inline and taken[1] is not None:
                        nxt = self._image_sub.handle.take_message(self._image_sub.msg_type, self._image_sub.raw)
                        if nxt is None:
                            break
                        more.append(nxt[0])
                    happened = [(h.callback, h.take_data()) for h in events if h.is_ready(wait_set)]
            except Exception as exc:  # noqa: BLE001 - destroyed or shut down under us (InvalidHandle, RCLError)
                if self._stop or not self.context.ok():
                    return
                with self.stats.lock:       # a take that failed (rmw): said, and the input goes on
                    self.stats.rejected_images += 1
                    self.stats.last_image_error = f"taking a message failed: {type(exc).__name__}: {exc}"
                self.get_logger().error(self.stats.last_image_error)
                time.sleep(_TAKE_WAIT_NS * 1e-9)
                continue
            calls = [(callback, event) for callback, event in happened if callback is not None and event]
            calls += [(callback, msg_info[0]) for callback, msg_info in zip(callbacks, taken) if msg_info is not None]
            calls += [(self._on_image, m) for m in more]
            for callback, arg in calls:       # QoS events first (rclpy's default: a warning), then messages
                try:
                    callback(arg)
                except Exception as exc:  # noqa: BLE001 - a bad message must never stop the input
                    with self.stats.lock:
                        self.stats.rejected_images += 1
                        self.stats.last_image_error = f"internal error on a message: {type(exc).__name__}: {exc}"
                    self.get_logger().error(self.stats.last_image_error)
            image = taken[1]
            if image is not None:
                stages.taken += 1 + len(more)
                stages.age += max(0.0, time.time_ns() - convert.stamp_ns(image[0])) * 1e-9
                stages.wall["take"] += time.perf_counter() - t0
                stages.cpu["take"] += time.thread_time() - c0
            msg, self._latest = self._latest, None
            if msg is not None and not self._guarded_process(msg):
                return
            msg = image = taken = more = calls = None     # freed before the next take, not after it

    def _work(self) -> None:
        _name_native_thread("vps_worker")
        while True:
            with self._cv:
                while not self._pending and not self._stop:
                    self._cv.wait(0.2)
                if self._stop:
                    return
                msg, queued = self._pending.popleft()
            self.stages.wall["handoff"] += time.perf_counter() - queued
            if not self._guarded_process(msg):
                return
            msg = None

    def _guarded_process(self, msg) -> bool:
        """``_process`` that never raises: False when the node is shutting down."""
        try:
            self._process(msg)
        except Exception as exc:  # noqa: BLE001 - a bad frame must never stop the node
            if not self.context.ok():
                return False      # shutting down (SIGINT): the publishers are gone
            with self.stats.lock:
                self.stats.rejected_images += 1
                self.stats.last_image_error = f"internal error on a frame: {type(exc).__name__}: {exc}"
            self.get_logger().error(self.stats.last_image_error)
        return True

    def _tracker_for(self, cfg: CentroidConfig) -> PoseTracker:
        if self._tracker is None or self._tracker_config is not cfg:
            self._tracker = PoseTracker(cfg.target, None, cfg.pose, block_size=cfg.block_size,
                                        move_threshold_m=cfg.move_threshold_m,
                                        move_threshold_rad=cfg.move_threshold_rad,
                                        reidentify_every=cfg.full_search_every)
            self._features = FeatureTracker(cfg.extract, TrackOptions(full_every=cfg.full_search_every))
            self._averager = CentroidAverager(cfg.block_size, cfg.move_threshold_px)
            self._tracker_config = cfg
        return self._tracker

    def _reject(self, why: str, *, over_budget: bool = False) -> None:
        with self.stats.lock:
            self.stats.rejected_images += 1
            self.stats.over_budget += over_budget
            self.stats.last_image_error = why
            self.stats.last_ok = False

    def _process(self, msg) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        stages = self.stages
        cfg = self._config
        stamp = convert.stamp_ns(msg)
        frame_id = msg.header.frame_id
        if not self._compressed:
            pixels = int(msg.width) * int(msg.height)
            if pixels > cfg.max_image_pixels:
                self._reject(f"image rejected: {msg.width}x{msg.height} = {pixels} px, more than max_image_pixels "
                             f"{cfg.max_image_pixels}")
                return
        try:
            if self._compressed:
                gray = image_from_compressed(msg.data, str(msg.format), max_pixels=cfg.max_image_pixels)
            else:
                gray = convert.gray_from_image_msg(msg)
        except (VpsError, ValueError) as exc:
            with self.stats.lock:
                self.stats.rejected_images += 1
                self.stats.last_image_error = f"image rejected: {exc}"
                self.stats.last_ok = False
            return
        t1, c1 = time.perf_counter(), time.thread_time()
        stages.wall["convert"] += t1 - t0
        stages.cpu["convert"] += c1 - c0
        tracker = self._tracker_for(cfg)
        camera = self._camera
        size_note = ""
        if camera is not None and (camera.width, camera.height) != (gray.shape[1], gray.shape[0]):
            size_note = (f"image {gray.shape[1]}x{gray.shape[0]} does not match CameraInfo "
                         f"{camera.width}x{camera.height}")
            camera = None
        tracker.camera = camera
        features = self._features.update(gray)     # extract's result: tracked, or a full search
        spent = time.perf_counter() - t0
        if spent > cfg.frame_budget_s:         # checked between stages: OpenCV calls cannot be interrupted
            self._reject(f"frame abandoned after extraction: {spent:.3g} s, over frame_budget_s "
                         f"{cfg.frame_budget_s:g}", over_budget=True)
            return
        if self._base_ns is None:
            self._base_ns = stamp
        step = tracker.process(features, stamp_s=(stamp - self._base_ns) * 1e-9,
                               searched=self._features.last_full)
        ident, est = step.identification, step.estimate
        if not est and camera is not None:
            self._features.reset("no pose on the last frame")   # search the next frame in full
        elif est:
            fix_mmap_threshold(gray.nbytes)     # a camera frame: its size and below stay on the heap
        ids = np.asarray(ident.ids, np.int64)
        xy = np.asarray(ident.image_xy, np.float64).reshape(-1, 2)
        area = np.asarray(features.area, np.float64)[ident.feature_index] if len(ids) else np.zeros(0)
        corrected = np.full((len(ids), 2), np.nan)
        if est:
            pos = np.searchsorted(ids, est.ids)
            corrected[pos] = est.corrected_xy
        t2, c2 = time.perf_counter(), time.thread_time()
        stages.wall["process"] += t2 - t1
        stages.cpu["process"] += c2 - c1
        self.pub_centroids.publish(self._messages.centroids(ids, xy, area, corrected, stamp, frame_id))
        if est and self.pub_pose.get_subscription_count():     # built only for a listener
            self.pub_pose.publish(self._messages.pose_stamped(est.pose, stamp, frame_id))
        self.outputs.publish(gray=gray, stamp_ns=stamp, frame_id=frame_id, target=cfg.target, ids=ids, xy=xy,
                             area=area, camera=camera, pose=est.pose if est else None)
        avg = step.averaged
        if avg is not None:
            avg_ns = self._base_ns + int(round(avg.stamp_s * 1e9))
            self.pub_pose_avg.publish(convert.pose_with_covariance_msg(avg.pose, avg.covariance, avg_ns, frame_id))
        cavg = None
        if len(ids):
            cavg = self._averager.add(ids, xy, area, corrected, stamp, frame_id, restart=step.block_restarted)
            if cavg is not None:
                self.pub_centroids_avg.publish(convert.pointcloud2_msg(
                    cavg.ids, cavg.xy, cavg.area, cavg.xy_corrected, stamp_ns_=cavg.stamp_ns, frame_id=frame_id,
                    n=cavg.n, std_xy=cavg.std_xy))
        stages.wall["publish"] += time.perf_counter() - t2
        stages.cpu["publish"] += time.thread_time() - c2
        done_ns = self.get_clock().now().nanoseconds
        reason = None
        if not est:
            reason = size_note or self.stats.last_info_error or est.reason
            if features.reason and features.reason not in reason:
                reason = f"{reason} ({features.reason})"
        with self.stats.lock:
            s = self.stats
            s.processed += 1
            s.last_image_error = ""
            s.last_features = int(len(features.xy))
            s.last_identified = int(len(ids))
            s.last_extract_reason = features.reason or ""
            s.last_ok = bool(est)
            if est:
                s.poses += 1
            else:
                s.no_pose += 1
                s.last_no_pose = reason
                key = reason.split(":")[0][:80]
                if key in s.no_pose_reasons or len(s.no_pose_reasons) < 20:
                    s.no_pose_reasons[key] += 1
            s.averaged_poses += avg is not None
            s.averaged_centroids += cavg is not None
            s.block_restarts += bool(step.block_restarted)
            s.latency_ms.append((done_ns - stamp) * 1e-6)
            s.processing_ms.append((time.perf_counter() - t0) * 1e3)
            s.worst_processing_ms = max(s.worst_processing_ms, s.processing_ms[-1])
            s.done_times.append(time.monotonic())

    # ---- diagnostics ----------------------------------------------------------------------
    def diagnostic_status(self) -> DiagnosticStatusSpec:
        """What /diagnostics says now."""
        now = time.monotonic()
        with self.stats.lock:
            s = self.stats
            window = self._diag_period_s * max(1, 3)
            recent = [t for t in s.done_times if now - t <= window]
            rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
            lat = np.array(s.latency_ms) if s.latency_ms else np.array([np.nan])
            proc = np.array(s.processing_ms) if s.processing_ms else np.array([np.nan])
            dropped = s.superseded + s.gaps.missing
            values = (
                ("rate_hz", f"{rate:.2f}"),
                ("latency_ms_p50", f"{np.percentile(lat, 50):.2f}"),
                ("latency_ms_max", f"{np.max(lat):.2f}"),
                ("processing_ms_p50", f"{np.percentile(proc, 50):.2f}"),
                ("frames_received", str(s.received)),
                ("frames_processed", str(s.processed)),
                ("frames_dropped", str(dropped)),
                ("frames_dropped_node", str(s.superseded)),
                ("frames_missing_stamps", str(s.gaps.missing)),
                ("stamps_out_of_order", str(s.gaps.out_of_order)),
                ("stamp_jumps", str(s.gaps.jumps)),
                ("frames_over_budget", str(s.over_budget)),
                ("full_searches", str(self._features.full_searches)),
                ("tracked_frames", str(self._features.tracked_frames)),
                ("processing_ms_max", f"{s.worst_processing_ms:.2f}"),
                ("camera_period_s", f"{s.gaps.period_s:.6f}"),
                ("features_found", str(s.last_features)),
                ("features_identified", str(s.last_identified)),
                ("poses", str(s.poses)),
                ("frames_without_pose", str(s.no_pose)),
                ("no_pose_reason", s.last_no_pose if not s.last_ok else ""),
                ("no_pose_reasons", "; ".join(f"{k}: {v}" for k, v in s.no_pose_reasons.most_common(5))),
                ("images_rejected", str(s.rejected_images)),
                ("image_error", s.last_image_error),
                ("camera_info_rejected", str(s.rejected_info)),
                ("camera_info_error", s.last_info_error),
                ("averaged_poses", str(s.averaged_poses)),
                ("averaged_centroids", str(s.averaged_centroids)),
                ("block_restarts", str(s.block_restarts)),
                ("block_size", str(self._config.block_size)),
                ("estimator", self._config.extract.estimator),
            ) + self.stages.values()
            if s.last_image_error:
                level, message = convert.ERROR, s.last_image_error
            elif s.processed == 0:
                level, message = convert.WARN, "no image processed yet"
            elif not s.last_ok:
                level, message = convert.WARN, f"no pose: {s.last_no_pose}"
            elif s.last_info_error:
                level, message = convert.WARN, s.last_info_error
            else:
                level, message = convert.OK, f"pose from {s.last_identified} features"
        return DiagnosticStatusSpec(DIAG_NAME, level, message, self.get_fully_qualified_name(), values)

    def _publish_diagnostics(self) -> None:
        self.pub_diag.publish(convert.diagnostic_array_msg([self.diagnostic_status()],
                                                           self.get_clock().now().nanoseconds))
        release_free_memory()                   # on the timer's thread, not the frames'; at most every 5 s

    # ---- shutdown -------------------------------------------------------------------------
    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        for thread in (self._taker, self._worker):
            if thread is not None and thread.is_alive() and threading.current_thread() is not thread:
                thread.join(timeout=5.0)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """``centroid_node`` executable."""
    return spin_node(CentroidNode, args, name="centroid_node", specs=CENTROID_PARAMETERS + OUTPUT_PARAMETERS,
                     description=__doc__.split("\n\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
