"""Node ``player``: replays an MCAP recording onto its topics (``ros2 bag play`` for a
pip-installed ROS, which has none).

``ros2 run vps_centroid player --ros-args -p bag:=run1.mcap -p rate:=4.0 -p loop:=true``

Plays a ``.mcap`` file or a rosbag2 directory, as the package's recorder or ``vps_analysis
simulate`` write it or as ``ros2 bag record -s mcap`` does, with the original timing
(log times) scaled by ``rate``, from ``start_offset_s`` into the recording, once or in a
loop. Messages are published serialized, exactly the recorded CDR bytes (never decoded),
so a replayed frame is bit-identical to the recorded one and any installed message type
plays. Each topic is offered the QoS its publishers offered when it was recorded (channel
metadata ``offered_qos_profiles``; reliable only if all of them were, transient local
only if all of them were, as ``ros2 bag play`` adapts it).

``topics`` chooses what is played (default all); ``remap`` renames (``from:=to``; ROS's
own ``-r from:=to`` works too). ``clock_hz`` > 0 publishes ``/clock``
(rosgraph_msgs/Clock) with the recording's time at that rate, for nodes run with
``use_sim_time``. ``wait_for_subscribers`` holds playback (up to ``wait_timeout_s``)
until every played topic has that many subscribers, so no first frames are lost to DDS
discovery. The process ends when playback ends (unless ``loop``).

Parameters: :data:`PLAYER_PARAMETERS`.
"""
from __future__ import annotations

import threading
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from vps_centroid.bagio.raw import QosSpec, RawRecording
from vps_centroid.errors import ParameterError, RecordingError

from .params import Spec, declare_all, values_of
from .recorder import message_class
from .spin import spin_node

__all__ = ["Player", "PLAYER_PARAMETERS", "parse_remaps", "qos_profile", "main"]

PLAYER_PARAMETERS = (
    Spec("bag", "", "the recording to play: a .mcap file or a rosbag2 directory of them", read_only=True),
    Spec("rate", 1.0, "playback rate factor (4.0: four times as fast as recorded)", range=(0.001, 1000.0),
         read_only=True),
    Spec("start_offset_s", 0.0, "start this many seconds after the recording's first message",
         range=(0.0, 1.0e9), read_only=True),
    Spec("loop", False, "play again from the start offset when the end is reached", read_only=True),
    Spec("topics", [""], "topics to play (absolute names as recorded); empty: all", read_only=True),
    Spec("remap", [""], "'from:=to' renames of recorded topics (ROS's -r from:=to works too)", read_only=True),
    Spec("clock_hz", 0.0, "publish /clock (the recording's time) at this rate (Hz); 0: no /clock",
         range=(0.0, 10000.0), read_only=True),
    Spec("delay_s", 0.0, "wait this long (s) after start-up before playing", range=(0.0, 3600.0), read_only=True),
    Spec("wait_for_subscribers", 0, "before playing, wait until every played topic has this many subscribers",
         range=(0, 1000), read_only=True),
    Spec("wait_timeout_s", 30.0, "stop waiting for subscribers after this long (s) and play",
         range=(0.0, 3600.0), read_only=True),
    Spec("exit_when_done", True, "end the process when playback ends (never with loop)", read_only=True),
)


def parse_remaps(entries) -> dict:
    """``['from:=to', ...]`` -> ``{'/from': '/to'}`` (names made absolute; '' entries skipped).

    Raises
    ------
    ParameterError
        An entry that is not ``from:=to``.
    """
    out = {}
    for e in entries:
        if not e:
            continue
        src, sep, dst = str(e).partition(":=")
        if not sep or not src.strip() or not dst.strip():
            raise ParameterError(f"remap entry {e!r} is not 'from:=to'")
        out["/" + src.strip().lstrip("/")] = "/" + dst.strip().lstrip("/")
    return out


def qos_profile(spec: QosSpec) -> QoSProfile:
    """:class:`~vps_centroid.bagio.raw.QosSpec` -> rclpy QoSProfile (KEEP_LAST)."""
    rel = ReliabilityPolicy.RELIABLE if spec.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    dur = DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local" else DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, int(spec.depth)), reliability=rel,
                      durability=dur)


class Player(Node):
    """See the module docstring. ``done`` completes when playback has ended."""

    def __init__(self, **kwargs):
        super().__init__("player", **kwargs)
        declare_all(self, PLAYER_PARAMETERS)
        v = values_of(self, PLAYER_PARAMETERS)
        if not v["bag"]:
            raise ParameterError("bag is not set: -p bag:=RECORDING.mcap")
        self.recording = RawRecording(v["bag"])
        self.rate = float(v["rate"])
        self.loop = bool(v["loop"])
        self.exit_when_done = bool(v["exit_when_done"]) and not self.loop
        remaps = parse_remaps(v["remap"])
        wanted = ["/" + t.lstrip("/") for t in v["topics"] if t]
        unknown = [t for t in wanted if t not in self.recording.topics]
        if unknown:
            self.get_logger().warning(f"not in {self.recording.path.name}, not played: {', '.join(unknown)} "
                                      f"(it has {', '.join(sorted(self.recording.topics))})")
        play = [t for t in (wanted or sorted(self.recording.topics)) if t in self.recording.topics]
        self._pubs = {}
        for topic in play:
            info = self.recording.topics[topic]
            try:
                cls = message_class(info.msgtype)
            except RecordingError as err:
                self.get_logger().warning(f"{topic} not played: {err}")
                continue
            self._pubs[topic] = self.create_publisher(cls, remaps.get(topic, topic), qos_profile(info.qos))
        if not self._pubs:
            raise RecordingError(f"nothing to play in {self.recording.path}")
        self._first_ns = self.recording.start_ns
        self._start_ns = None if self._first_ns is None else self._first_ns + int(round(v["start_offset_s"] * 1e9))
        self._delay_s = float(v["delay_s"])
        self._wait_subs = int(v["wait_for_subscribers"])
        self._wait_timeout_s = float(v["wait_timeout_s"])
        self.done = Future()
        self.published = 0
        self.loops = 0
        self.max_late_s = 0.0              # the latest a message was published after its time
        self._stop = threading.Event()
        self._clock_lock = threading.Lock()
        self._clock_anchor = None          # (monotonic s, recording ns) of playback's time origin
        self._clock_pub = None
        if float(v["clock_hz"]) > 0:
            from rosgraph_msgs.msg import Clock

            self._clock_pub = self.create_publisher(Clock, "/clock", 10)
            self.create_timer(1.0 / float(v["clock_hz"]), self._publish_clock)
        self._thread = threading.Thread(target=self._play, name="player", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"playing {len(self._pubs)} topic(s) of {self.recording.path} at {self.rate:g}x"
            + (f" from {v['start_offset_s']:g} s" if v["start_offset_s"] else "") + (", looping" if self.loop else "")
            + "".join(f"; {t} -> {remaps[t]}" for t in self._pubs if t in remaps))

    @property
    def playing(self) -> list:
        """The recorded topics being played."""
        return list(self._pubs)

    # ---- playback -----------------------------------------------------------------------
    def _wait_for_subscribers(self) -> None:
        end = time.monotonic() + self._wait_timeout_s
        while not self._stop.is_set():
            short = {t: p.get_subscription_count() for t, p in self._pubs.items()
                     if p.get_subscription_count() < self._wait_subs}
            if not short:
                return
            if time.monotonic() >= end:
                self.get_logger().warning("playing although not every topic has its subscribers: "
                                          + ", ".join(f"{t} {n}" for t, n in short.items()))
                return
            self._stop.wait(0.05)

    def _play(self) -> None:
        try:
            if self._delay_s:
                self._stop.wait(self._delay_s)
            if self._wait_subs:
                self._wait_for_subscribers()
            while not self._stop.is_set() and self._start_ns is not None:
                self._play_once()
                self.loops += 1
                if not self.loop:
                    break
            self.get_logger().info(f"played {self.published} messages ({self.loops} pass(es)), at most "
                                   f"{self.max_late_s * 1e3:.1f} ms after its time")
        except Exception as exc:  # noqa: BLE001 - reported, then the process ends
            if self.context.ok():
                self.get_logger().error(f"playback stopped: {type(exc).__name__}: {exc}")
        finally:
            if self.exit_when_done or self._stop.is_set():
                self.done.set_result(self.published)

    def _play_once(self) -> None:
        t0 = time.monotonic()
        with self._clock_lock:
            self._clock_anchor = (t0, self._start_ns)
        for m in self.recording.messages(self._pubs, start_ns=self._start_ns):
            due = t0 + (m.log_time_ns - self._start_ns) * 1e-9 / self.rate
            wait = due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                return
            self.max_late_s = max(self.max_late_s, -wait)
            if self._stop.is_set() or not self.context.ok():
                return
            self._pubs[m.topic].publish(m.data)
            self.published += 1

    def _publish_clock(self) -> None:
        with self._clock_lock:
            anchor = self._clock_anchor
        if anchor is None:
            return
        from rosgraph_msgs.msg import Clock

        from .convert import time_msg

        now_ns = anchor[1] + int((time.monotonic() - anchor[0]) * self.rate * 1e9)
        self._clock_pub.publish(Clock(clock=time_msg(now_ns)))

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """``player`` executable."""
    return spin_node(Player, args, name="player", specs=PLAYER_PARAMETERS, description=__doc__.split("\n\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
