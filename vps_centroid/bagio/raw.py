"""Serialized messages out of a rosbag2-compatible MCAP recording, undecoded (no rclpy).

What the ``player`` node needs and nothing more: each topic's type, the QoS its publishers
offered when it was recorded (the channel metadata ``offered_qos_profiles`` that
``ros2 bag record`` and the package's recorder write), and the messages' CDR bytes with
their log times, in log-time order. The offline tool's decoding reader is
:mod:`vps_analysis.bag.reader`; this one never decodes, so any message type plays.

A recording is one ``.mcap`` file or a rosbag2 directory of them (played in name order).
A file without a summary (a recording killed before it finished) is streamed up to its
last complete record.
"""
from __future__ import annotations

import io
import struct
from dataclasses import dataclass
from pathlib import Path

import yaml

from vps_centroid.errors import RecordingError

__all__ = ["RawTopic", "RawMessage", "RawRecording", "QosSpec", "qos_of_offers"]

MAGIC = b"\x89MCAP0\r\n"

#: rosbag2 before Iron wrote QoS enums as the rmw integers
_RELIABILITY = {1: "reliable", 2: "best_effort", 0: "system_default", 3: "unknown"}
_DURABILITY = {1: "transient_local", 2: "volatile", 0: "system_default", 3: "unknown"}
_HISTORY = {1: "keep_last", 2: "keep_all", 0: "system_default", 3: "unknown"}


def _norm_type(name: str) -> str:
    parts = str(name).strip("/").split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else "/".join(parts)


@dataclass(frozen=True)
class QosSpec:
    """The QoS a player offers on one topic (rmw policy names as rosbag2 writes them)."""

    reliability: str = "reliable"
    durability: str = "volatile"
    depth: int = 10


def _policy(value, table, default: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        value = table.get(value, default)
    value = str(value).lower() if value is not None else default
    return value if value in table.values() else default


def qos_of_offers(offered_yaml: str) -> QosSpec:
    """The QoS to offer when playing a topic back, from its recorded ``offered_qos_profiles``.

    As ``ros2 bag play`` adapts it: reliable only if every recorded publisher was reliable,
    transient local only if every one was; depth the largest recorded KEEP_LAST depth
    (10 when none is known). Empty or unreadable metadata gives reliable, volatile, 10.
    Accepts both the string enums of rosbag2 since Iron and the integers of older ones.
    """
    try:
        offers = yaml.safe_load(offered_yaml or "") or []
    except yaml.YAMLError:
        offers = []
    if isinstance(offers, dict):
        offers = [offers]
    offers = [o for o in offers if isinstance(o, dict)]
    if not offers:
        return QosSpec()
    rel = [_policy(o.get("reliability"), _RELIABILITY, "reliable") for o in offers]
    dur = [_policy(o.get("durability"), _DURABILITY, "volatile") for o in offers]
    depths = [int(o.get("depth") or 0) for o in offers
              if _policy(o.get("history"), _HISTORY, "keep_last") == "keep_last"]
    return QosSpec(reliability="reliable" if all(r == "reliable" for r in rel) else "best_effort",
                   durability="transient_local" if all(d == "transient_local" for d in dur) else "volatile",
                   depth=max(depths + [0]) or 10)


@dataclass(frozen=True)
class RawTopic:
    """One recorded topic: name, ``pkg/msg/Type``, rosbag2 offered-QoS YAML, RIHS01 hash."""

    topic: str
    msgtype: str
    offered_qos: str = ""
    type_hash: str = ""

    @property
    def qos(self) -> QosSpec:
        return qos_of_offers(self.offered_qos)


@dataclass(frozen=True)
class RawMessage:
    """One serialized message: topic, log time (ns), CDR bytes."""

    topic: str
    log_time_ns: int
    data: bytes


class _File:
    def __init__(self, path: Path):
        from mcap.reader import SeekingReader

        self.path = path
        try:
            size = path.stat().st_size
            with open(path, "rb") as f:
                head = f.read(8)
        except OSError as err:
            raise RecordingError(f"cannot read {path}: {err.strerror}") from None
        if head != MAGIC:
            raise RecordingError(f"{path} is not an MCAP file (starts with {head!r})")
        self.summary = None
        if size >= 8 + 37:
            with open(path, "rb") as f:
                f.seek(-8, io.SEEK_END)
                if f.read(8) == MAGIC:
                    try:
                        f.seek(0)
                        self.summary = SeekingReader(f).get_summary()
                    except Exception:  # noqa: BLE001 - a damaged summary is treated as no summary
                        self.summary = None
        self.topics: dict[str, RawTopic] = {}
        if self.summary is not None and self.summary.chunk_indexes:
            for c in self.summary.channels.values():
                self._add_channel(c, self.summary.schemas.get(c.schema_id))
        else:
            self.summary = None
            for _ in self._stream(None):
                pass

    def _add_channel(self, channel, schema) -> None:
        meta = dict(channel.metadata)
        self.topics.setdefault(channel.topic, RawTopic(
            channel.topic, _norm_type(schema.name) if schema is not None else "",
            str(meta.get("offered_qos_profiles", "")), str(meta.get("topic_type_hash", ""))))

    def _stream(self, topics, start_ns=None):
        from mcap.exceptions import McapError
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas, channels = {}, {}
        with open(self.path, "rb") as f:
            f.seek(8)
            reader = StreamReader(f, skip_magic=True)
            try:
                for rec in reader.records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec.topic
                        self._add_channel(rec, schemas.get(rec.schema_id))
                    elif isinstance(rec, Message):
                        topic = channels.get(rec.channel_id)
                        if (topics is None or topic in topics) and (start_ns is None or rec.log_time >= start_ns):
                            yield RawMessage(topic, int(rec.log_time), bytes(rec.data))
            except (McapError, EOFError, struct.error, ValueError):
                return                  # truncated: what came before is what there is

    def messages(self, topics, start_ns=None):
        if self.summary is None:
            yield from self._stream(topics, start_ns)
            return
        from mcap.reader import SeekingReader

        with open(self.path, "rb") as f:
            try:
                for _, channel, msg in SeekingReader(f).iter_messages(
                        topics=sorted(topics) if topics is not None else None, starting_at=start_ns,
                        log_time_order=True):
                    yield RawMessage(channel.topic, int(msg.log_time), bytes(msg.data))
            except Exception as err:  # noqa: BLE001 - any library failure here is a damaged file
                raise RecordingError(f"{self.path.name}: damaged MCAP data: {err}") from None


class RawRecording:
    """A recording opened for playing its serialized messages.

    Parameters
    ----------
    path : str or Path
        A ``.mcap`` file or a rosbag2 directory holding ``.mcap`` files.

    Attributes
    ----------
    topics : dict of str to RawTopic
    """

    def __init__(self, path):
        self.path = Path(path).expanduser()
        if self.path.is_dir():
            files = sorted(self.path.glob("*.mcap"))
            if not files:
                raise RecordingError(f"{self.path} holds no .mcap file")
        elif self.path.exists():
            files = [self.path]
        else:
            raise RecordingError(f"recording {self.path} does not exist")
        self._files = [_File(p) for p in files]
        self.topics: dict[str, RawTopic] = {}
        for f in self._files:
            for t, info in f.topics.items():
                self.topics.setdefault(t, info)

    @property
    def start_ns(self) -> int | None:
        """Log time of the first message (None for an empty recording)."""
        for m in self.messages():
            return m.log_time_ns
        return None

    def messages(self, topics=None, *, start_ns: int | None = None):
        """Yield :class:`RawMessage` of ``topics`` (all when None) from log time ``start_ns`` on,
        in log-time order (file order for a file without a summary)."""
        want = None if topics is None else set(topics)
        for f in self._files:
            yield from f.messages(want, start_ns)
