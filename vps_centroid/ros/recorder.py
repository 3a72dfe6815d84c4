"""Node ``recorder``: raw subscriptions written to a rosbag2-compatible MCAP file.

``ros2 run vps_centroid recorder --ros-args -p output:=run1.mcap``

Parameters
----------
output : str
    The ``.mcap`` file (default ``vps_YYYYmmdd_HHMMSS.mcap`` in the working directory).
topics : string array
    Topics to record (relative names resolve in the node's namespace). Default: what
    ``synthetic_camera`` and ``centroid_node`` publish.
types : string array
    ``topic:pkg/msg/Type`` entries for topics whose type should not wait for the graph.
compression : str
    ``zstd`` (default) or ``none``.
chunk_size : int, bytes
    Uncompressed chunk size at which a chunk is written and flushed (default 1 MiB).
flush_interval_s : float, s
    A pending chunk is also written after this long (default 1 s), so that ``kill -9``
    loses at most about this much.
discovery_period_s : float, s
    How often the graph is polled for topics not yet subscribed (default 0.5 s).

Messages arrive serialized (``raw=True``) and are written as they are, with the
receive time as log time, the publishers' offered QoS in rosbag2's YAML and the RIHS01
type hash in the channel metadata. The subscription QoS adapts to the publishers as
``ros2 bag record`` does (reliable only if every publisher is; transient local only if
every publisher is). SIGINT and SIGTERM are handled by the node itself (rclpy's handlers
are not installed): the file is finished (last chunk, summary) before the process exits.
"""
from __future__ import annotations

import importlib
import signal
import threading
import time
from pathlib import Path

import rclpy
import rclpy.executors
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from vps_centroid.bagio import BagWriter, normalize_msgtype, type_hash_of, typestore
from vps_centroid.errors import RecordingError

from .convert import qos_profile_yaml_of, type_hash_text
from .params import Spec, declare_all
from .spin import log_parameter_changes, startup

__all__ = ["Recorder", "DEFAULT_TOPICS", "main", "message_class", "recorder_parameters"]

DEFAULT_TOPICS = ["camera/image_raw", "camera/camera_info", "centroids", "pose", "pose_averaged",
                  "centroids_averaged", "/diagnostics"]


def recorder_parameters(stamp: str = "YYYYmmdd_HHMMSS") -> tuple:
    """The recorder's declared parameters (``stamp`` names the default output file)."""
    return (
        Spec("output", f"vps_{stamp}.mcap", "the .mcap file to write"),
        Spec("topics", DEFAULT_TOPICS, "topics to record (relative names resolve in the node's namespace, "
             "remapping rules (-r) apply)"),
        Spec("types", Parameter.Type.STRING_ARRAY, "'topic:pkg/msg/Type' for topics not to wait for"),
        Spec("compression", "zstd", "chunk compression: zstd, lz4 or none"),
        Spec("chunk_size", 1 << 20, "uncompressed bytes per chunk (written and flushed when full)"),
        Spec("flush_interval_s", 1.0, "a pending chunk is written after this many seconds"),
        Spec("discovery_period_s", 0.5, "how often the graph is polled for topics not yet subscribed"),
        Spec("follow_nodes", ["centroid_node"], "also record every topic these nodes subscribe to, as they are "
             "remapped (a camera driver's topics); [''] for none"),
    )


def message_class(msgtype: str):
    """``pkg/msg/Type`` -> the rclpy message class (imported from ``pkg.msg``)."""
    pkg, sub, name = normalize_msgtype(msgtype).split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.{sub}"), name)
    except (ImportError, AttributeError):
        raise RecordingError(f"message type {msgtype!r} is not installed (no Python module {pkg}.{sub})") from None


def adapted_qos(publisher_profiles, depth: int = 100) -> QoSProfile:
    """Subscription QoS matching every publisher, as ``ros2 bag record`` chooses it."""
    reliable = bool(publisher_profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    transient = bool(publisher_profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


class Recorder(Node):
    """Record topics to MCAP. Call :meth:`close` to finish the file (``main`` does)."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        declare_all(self, recorder_parameters(time.strftime("%Y%m%d_%H%M%S")))
        p = self.get_parameter
        comp = p("compression").value
        flush_s = float(p("flush_interval_s").value)
        out = p("output").value
        if not isinstance(out, str) or not out.strip():
            raise RecordingError(f"output must name a .mcap file, got {out!r}")
        self.output = Path(out).expanduser()
        if self.output.suffix != ".mcap":
            raise RecordingError(f"output {str(self.output)!r} must end in .mcap")
        self._types: dict[str, str] = {}
        try:
            type_entries = list(p("types").value or [])
        except ParameterUninitializedException:
            type_entries = []
        for entry in type_entries:
            topic, sep, typ = entry.rpartition(":")
            if not sep or not topic:
                raise RecordingError(f"types entry {entry!r} is not 'topic:pkg/msg/Type'")
            self._types[self.resolve_topic_name(topic)] = normalize_msgtype(typ)
        self.wanted = [self.resolve_topic_name(t) for t in p("topics").value]
        self.writer = BagWriter(self.output, compression=None if comp in ("none", "") else comp,
                                chunk_size=int(p("chunk_size").value), flush_interval_s=flush_s)
        self.counts: dict[str, int] = {}
        self._subs: dict = {}
        self._lock = threading.Lock()
        self._closed = False
        self._discover()
        self._discovery_timer = self.create_timer(float(p("discovery_period_s").value), self._discover)
        self._flush_timer = self.create_timer(flush_s, self._flush)
        self._follow = [n for n in p("follow_nodes").value if n]
        self.get_logger().info(f"recording {len(self.wanted)} topics to {self.output}: {', '.join(self.wanted)}"
                               + (f" (and the inputs of {', '.join(self._follow)})" if self._follow else ""))

    # ---- subscriptions --------------------------------------------------------------
    def _follow_inputs(self) -> None:
        """Add the topics the followed nodes subscribe to (remapped as they run) to ``wanted``."""
        for name in getattr(self, "_follow", ()):
            ns, _, base = name.rpartition("/")
            try:
                subs = self.get_subscriber_names_and_types_by_node(base, ns or "/")
            except Exception:  # noqa: BLE001 - the node is not (yet) in the graph
                continue
            for topic, _ in subs:
                if topic not in self.wanted and topic not in ("/parameter_events", "/clock", "/rosout"):
                    self.wanted.append(topic)
                    self.get_logger().info(f"following {name}'s input {topic}")

    def _discover(self) -> None:
        if self._closed:
            return
        self._follow_inputs()
        graph = dict(self.get_topic_names_and_types())
        for topic in self.wanted:
            if topic in self._subs:
                continue
            msgtype = self._types.get(topic) or next(iter(graph.get(topic, [])), None)
            if msgtype is None:
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs and topic not in self._types:
                continue
            self._subscribe(topic, normalize_msgtype(msgtype), pubs)

    def _subscribe(self, topic: str, msgtype: str, pubs) -> None:
        try:
            cls = message_class(msgtype)
        except RecordingError as err:
            self.get_logger().error(f"cannot record {topic}: {err}")
            self._subs[topic] = None
            return
        hashes = {type_hash_text(p.topic_type_hash) for p in pubs} - {""}
        type_hash = next(iter(hashes)) if len(hashes) == 1 else (
            type_hash_of(msgtype) if msgtype in typestore().types else "")
        offered = qos_profile_yaml_of([p.qos_profile for p in pubs])
        msgdef = None
        if msgtype not in typestore().types:
            msgdef = ""
            self.get_logger().warning(f"{msgtype} is unknown to rosbags: {topic} is recorded without a "
                                      "message definition")
        with self._lock:
            self.writer.add_topic(topic, msgtype, offered_qos=offered, type_hash=type_hash, msgdef=msgdef)
        self.counts[topic] = 0
        self._subs[topic] = self.create_subscription(
            cls, topic, lambda data, t=topic: self._on_message(t, data),
            adapted_qos([p.qos_profile for p in pubs]), raw=True)
        self.get_logger().info(f"recording {topic} ({msgtype}, {len(pubs)} publisher(s))")

    def _on_message(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._closed:
                return
            self.writer.write_raw(topic, self.get_clock().now().nanoseconds, data)
            self.counts[topic] += 1

    def _flush(self) -> None:
        with self._lock:
            if not self._closed and self.writer._pending:  # noqa: SLF001 - our own writer
                self.writer.flush()

    # ---- finishing ------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def close(self) -> None:
        """Stop recording and finish the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self.writer.close()
        for sub in self._subs.values():
            if sub is not None:
                self.destroy_subscription(sub)
        self.get_logger().info(f"wrote {self.message_count} messages to {self.output}: "
                               + ", ".join(f"{t} {n}" for t, n in self.counts.items()))
        if self.never_appeared:
            self.get_logger().warning(f"never appeared, not in {self.output.name}: {', '.join(self.never_appeared)}")

    @property
    def never_appeared(self) -> list:
        """Requested topics (as resolved and remapped) that no publisher ever offered."""
        return [t for t in self.wanted if self._subs.get(t) is None and not self.counts.get(t)]


def main(args=None) -> int:
    """``recorder`` executable: record until SIGINT/SIGTERM, then finish the file."""
    from rclpy.signals import SignalHandlerOptions

    code, warnings = startup(args, "recorder", recorder_parameters(), __doc__.split("\n\n")[0])
    if code is not None:
        return code
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - rcl's argument parser (e.g. '-p output:=' with no value)
        print(f"ERROR: recorder arguments: {' '.join(str(err).split())[:300]}", flush=True)
        return 2
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = Recorder()
        except (RecordingError, ParameterException) as err:
            print(f"ERROR: {err}".splitlines()[0], flush=True)
            return 2
        except Exception as err:  # noqa: BLE001 - rclpy's parameter errors (a wrong type, an empty value)
            if not isinstance(err, (_rclpy.RCLError, TypeError, ValueError)):
                raise
            text = " ".join(str(err).split())
            print(f"ERROR: recorder parameters: {text[:300]}", flush=True)
            return 2
        for w in warnings:
            node.get_logger().warning(w)
        log_parameter_changes(node, recorder_parameters())
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        return 0
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
        for s, h in previous.items():
            signal.signal(s, h)


if __name__ == "__main__":
    raise SystemExit(main())
