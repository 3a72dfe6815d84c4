"""Stream rosbag2 MCAP recordings (this package's and ``ros2 bag record -s mcap``'s)
without rclpy and without loading them whole.

Inputs: a ``FILE.mcap``, or a rosbag2 directory (``metadata.yaml`` + ``*.mcap`` files,
read in the order metadata.yaml lists them). Messages are decoded by
``mcap-ros2-support`` (objects with the ROS field names; ``uint8[]`` as ``bytes``).

A file without a valid footer and summary (the writer was killed, the copy was cut) is
read up to its last complete record: :attr:`BagReader.truncated` is set and one
:class:`TruncatedRecordingWarning` says where reading stops.
"""
from __future__ import annotations

import io
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vps_centroid.errors import RecordingError

from .messages import unpack_centroids

__all__ = ["open_bag", "BagReader", "Record", "Frame", "TruncatedRecordingWarning", "IMAGE_TYPE",
           "CAMERA_INFO_TYPE", "POINTCLOUD2_TYPE"]

MAGIC = b"\x89MCAP0\r\n"
IMAGE_TYPE = "sensor_msgs/msg/Image"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
POINTCLOUD2_TYPE = "sensor_msgs/msg/PointCloud2"
_OP_CHUNK, _OP_FOOTER, _OP_DATA_END = 0x06, 0x02, 0x0F


class TruncatedRecordingWarning(UserWarning):
    """A recording ends early; what precedes the cut is still read."""


@dataclass(frozen=True)
class Record:
    """One message: topic, log time (ns), decoded message, type name."""

    topic: str
    log_time_ns: int
    msg: object
    msgtype: str


@dataclass(frozen=True)
class Frame:
    """One image: header stamp (ns), log time (ns), 2-D gray uint8/uint16 array, frame_id."""

    stamp_ns: int
    log_time_ns: int
    image: np.ndarray
    frame_id: str = ""


def _norm_type(name: str) -> str:
    parts = name.strip("/").split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def stamp_ns(msg) -> int:
    """Header stamp of a decoded message, in ns."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


class _Limited(io.RawIOBase):
    """Read-only view of the first ``limit`` bytes of a binary file."""

    def __init__(self, f, limit: int):
        self._f, self._limit = f, limit

    def readable(self):
        return True

    def readinto(self, b):
        left = self._limit - self._f.tell()
        if left <= 0:
            return 0
        view = memoryview(b)[:left]
        return self._f.readinto(view)


@dataclass(frozen=True)
class _Channel:
    topic: str
    msgtype: str
    schema_id: int
    metadata: dict


class _McapFile:
    """One MCAP file: summary when it has one, else a scan of what is complete."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.size = path.stat().st_size
            with open(path, "rb") as f:
                head = f.read(8)
        except OSError as err:
            raise RecordingError(f"cannot read {path}: {err.strerror}") from None
        if head != MAGIC:
            raise RecordingError(f"{path} is not an MCAP file (starts with {head[:8]!r})")
        self.truncated = False
        self.stop_reason = ""
        self.readable_bytes = self.size
        self.summary = None
        self.schemas: dict[int, object] = {}
        self.channels: dict[int, _Channel] = {}
        self.message_count: int | None = None
        self._open()

    def _open(self) -> None:
        from mcap.reader import SeekingReader

        with open(self.path, "rb") as f:
            summary = None
            if self.size >= 8 + 37:
                f.seek(-8, io.SEEK_END)
                if f.read(8) == MAGIC:
                    try:
                        f.seek(0)
                        summary = SeekingReader(f).get_summary()
                    except Exception:  # noqa: BLE001 - a damaged summary is treated as no summary
                        summary = None
            if summary is not None and summary.chunk_indexes and summary.statistics is not None:
                self.summary = summary
                self.schemas = dict(summary.schemas)
                self.channels = {cid: _Channel(c.topic, _norm_type(summary.schemas[c.schema_id].name)
                                               if c.schema_id in summary.schemas else "", c.schema_id,
                                               dict(c.metadata))
                                 for cid, c in summary.channels.items()}
                self.message_count = int(summary.statistics.message_count)
                return
            self._scan(f)

    def _scan(self, f) -> None:
        """Walk record headers (no decompression) to the end of the last complete record,
        then read schemas and channels from what is complete."""
        pos, chunks, last_end_ns, complete = 8, 0, None, False
        while True:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = struct.unpack("<BQ", head)
            if op == 0 or pos + 9 + length > self.size:
                break
            if op == _OP_CHUNK:
                chunk_head = f.read(16)
                if len(chunk_head) == 16:
                    last_end_ns = struct.unpack("<QQ", chunk_head)[1]
                chunks += 1
            pos += 9 + length
            if op in (_OP_FOOTER, _OP_DATA_END):
                complete = op == _OP_FOOTER
                break
        self.readable_bytes = pos
        for _ in self._records(upto=pos):
            pass  # fills schemas/channels
        if complete:
            return  # unindexed but complete (e.g. written without a summary)
        self.truncated = True
        pct = 100.0 * pos / max(self.size, 1)
        when = f", last chunk ends at log time {last_end_ns} ns" if last_end_ns is not None else ""
        self.stop_reason = (f"{self.path.name} is truncated (no valid footer/summary): reading stops at byte "
                            f"{pos} of {self.size} ({pct:.0f} %), after {chunks} complete chunk(s){when}")

    def _records(self, upto: int, channel_filter=None):
        """Stream (channel, mcap Message) of complete records up to ``upto`` bytes."""
        from mcap.exceptions import McapError
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        with open(self.path, "rb") as f:
            reader = StreamReader(io.BufferedReader(_Limited(f, upto), buffer_size=1 << 20), skip_magic=True)
            f.seek(8)
            try:
                for rec in reader.records:
                    if isinstance(rec, Schema):
                        self.schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        name = self.schemas[rec.schema_id].name if rec.schema_id in self.schemas else ""
                        self.channels[rec.id] = _Channel(rec.topic, _norm_type(name), rec.schema_id,
                                                         dict(rec.metadata))
                    elif isinstance(rec, Message):
                        if channel_filter is None or rec.channel_id in channel_filter:
                            yield rec
            except (McapError, EOFError, struct.error, ValueError) as err:
                if f.tell() < upto:  # a damaged record inside the readable part
                    warnings.warn(f"{self.path.name}: stopped reading at byte {f.tell()}: {err}",
                                  TruncatedRecordingWarning, stacklevel=4)

    def messages(self, channel_ids):
        """Yield mcap Message records of the channels, in log-time order when indexed."""
        if self.summary is None:
            yield from self._records(self.readable_bytes, channel_ids)
            return
        from mcap.reader import SeekingReader

        topics = sorted({self.channels[c].topic for c in channel_ids})
        with open(self.path, "rb") as f:
            try:
                for _, _, msg in SeekingReader(f).iter_messages(topics=topics, log_time_order=True):
                    yield msg
            except Exception as err:  # noqa: BLE001 - any library failure here is a damaged file
                raise RecordingError(f"{self.path.name}: damaged MCAP data: {err}") from None


class BagReader:
    """A recording opened for streaming. Use :func:`open_bag`.

    Attributes
    ----------
    path : Path
    truncated : bool
        True when a file ends early (see :attr:`stop_reason`).
    stop_reason : str
        Where reading stops, for a truncated file ('' otherwise).
    """

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise RecordingError(f"recording {self.path} does not exist")
        self._files = [_McapFile(p) for p in self._file_list()]
        self.truncated = any(f.truncated for f in self._files)
        self.stop_reason = "; ".join(f.stop_reason for f in self._files if f.truncated)
        if self.truncated:
            warnings.warn(self.stop_reason, TruncatedRecordingWarning, stacklevel=3)
        self._decoders: dict = {}

    def _file_list(self) -> list[Path]:
        if self.path.is_file():
            return [self.path]
        meta = self.path / "metadata.yaml"
        if meta.exists():
            import yaml

            try:
                info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            except Exception as err:  # noqa: BLE001
                raise RecordingError(f"{meta} is not rosbag2 metadata: {err}") from None
            if info.get("storage_identifier", "mcap") != "mcap":
                raise RecordingError(f"{self.path} uses storage {info.get('storage_identifier')!r}; only mcap "
                                     "is read (convert it with `ros2 bag convert`)")
            files = [self.path / p for p in info.get("relative_file_paths", [])]
            if any(p.suffix != ".mcap" for p in files):
                raise RecordingError(f"{self.path} lists non-MCAP files {[p.name for p in files]}")
            files = [p for p in files if p.exists()] or sorted(self.path.glob("*.mcap"))
        else:
            files = sorted(self.path.glob("*.mcap"))
        if not files:
            raise RecordingError(f"{self.path} is a directory without .mcap files")
        return files

    # ---- what is in it -------------------------------------------------------------
    @property
    def topics(self) -> dict:
        """{topic: msgtype} (``pkg/msg/Type``)."""
        out = {}
        for f in self._files:
            for ch in f.channels.values():
                out.setdefault(ch.topic, ch.msgtype)
        return out

    @property
    def message_count(self) -> int | None:
        """Messages in the recording (None for a truncated file, where it is unknown
        without reading it)."""
        counts = [f.message_count for f in self._files]
        return None if any(c is None for c in counts) else sum(counts)

    def channel_metadata(self, topic: str) -> dict:
        """Channel metadata of a topic (``offered_qos_profiles``, ``topic_type_hash``)."""
        topic = self._resolve(topic)
        for f in self._files:
            for ch in f.channels.values():
                if ch.topic == topic:
                    return dict(ch.metadata)
        raise RecordingError(f"no topic {topic!r}")  # pragma: no cover - _resolve checked

    def _resolve(self, topic: str) -> str:
        topics = self.topics
        for cand in (topic, "/" + topic.lstrip("/"), topic.lstrip("/")):
            if cand in topics:
                return cand
        raise RecordingError(f"{self.path.name} has no topic {topic!r} (topics: {sorted(topics)})")

    def topic_of_type(self, msgtype: str, topic: str | None = None) -> str:
        """The topic given, or the only topic of ``msgtype``; with several, the one ending
        in ``image_raw``/``camera_info`` if unique, else a RecordingError listing them."""
        if topic is not None:
            return self._resolve(topic)
        cands = sorted(t for t, ty in self.topics.items() if ty == msgtype)
        if not cands:
            raise RecordingError(f"{self.path.name} has no {msgtype} topic (topics: {sorted(self.topics)})")
        if len(cands) > 1:
            pref = [t for t in cands if t.endswith(("image_raw", "camera_info"))]
            if len(pref) != 1:
                raise RecordingError(f"{self.path.name} has several {msgtype} topics {cands}: say which")
            return pref[0]
        return cands[0]

    # ---- streaming -----------------------------------------------------------------
    def _decoder(self, f: _McapFile, schema_id: int):
        key = (id(f), schema_id)
        if key not in self._decoders:
            from mcap_ros2.decoder import DecoderFactory

            schema = f.schemas.get(schema_id)
            if schema is None:
                raise RecordingError(f"{f.path.name}: channel without schema {schema_id}")
            dec = DecoderFactory().decoder_for("cdr", schema)
            if dec is None:
                raise RecordingError(f"{f.path.name}: cannot decode schema {schema.name!r} "
                                     f"(encoding {schema.encoding!r})")
            self._decoders[key] = dec
        return self._decoders[key]

    def messages(self, topics=None):
        """Yield :class:`Record` (topic, log_time_ns, decoded msg, msgtype), file by file,
        in log-time order within an indexed file and in file order within a truncated one.

        ``topics`` : iterable of names (with or without the leading ``/``) or None for all.
        """
        wanted = None if topics is None else {self._resolve(t) for t in ([topics] if isinstance(topics, str)
                                                                         else topics)}
        for f in self._files:
            ids = {cid for cid, ch in f.channels.items() if wanted is None or ch.topic in wanted}
            if not ids and f.summary is not None:
                continue
            for msg in f.messages(ids if f.summary is not None or wanted is not None else None):
                ch = f.channels.get(msg.channel_id)
                if ch is None or (wanted is not None and ch.topic not in wanted):
                    continue
                try:
                    decoded = self._decoder(f, ch.schema_id)(msg.data)
                except RecordingError:
                    raise
                except Exception as err:  # noqa: BLE001 - bad CDR in the file
                    raise RecordingError(f"{f.path.name}: cannot decode a {ch.msgtype} on {ch.topic} at "
                                         f"log time {msg.log_time}: {err}") from None
                yield Record(ch.topic, int(msg.log_time), decoded, ch.msgtype)

    def images(self, topic: str | None = None):
        """Yield :class:`Frame` of the image topic (found by type unless given).

        Frames whose encoding, size or step the package refuses raise
        :class:`~vps_centroid.errors.InvalidImageError` naming the fault.
        """
        from vps_centroid.image import image_from_buffer

        name = self.topic_of_type(IMAGE_TYPE, topic)
        for rec in self.messages([name]):
            m = rec.msg
            img = image_from_buffer(m.data, width=int(m.width), height=int(m.height), encoding=m.encoding,
                                    step=int(m.step), is_bigendian=bool(m.is_bigendian))
            yield Frame(stamp_ns(m), rec.log_time_ns, img, m.header.frame_id)

    def camera_info(self, topic: str | None = None):
        """CameraModel of the first CameraInfo (topic found by type unless given)."""
        from vps_centroid.camera import CameraModel

        name = self.topic_of_type(CAMERA_INFO_TYPE, topic)
        for rec in self.messages([name]):
            m = rec.msg
            return CameraModel.from_camera_info(width=int(m.width), height=int(m.height), k=list(m.k),
                                                d=list(m.d), p=list(m.p), distortion_model=m.distortion_model)
        raise RecordingError(f"{self.path.name}: topic {name} holds no CameraInfo message")

    def centroids(self, topic: str = "centroids"):
        """Yield :class:`~vps_analysis.bag.messages.CentroidCloud` per PointCloud2 message."""
        name = self._resolve(topic)
        if self.topics[name] != POINTCLOUD2_TYPE:
            raise RecordingError(f"topic {name} has type {self.topics[name]}, not {POINTCLOUD2_TYPE}")
        for rec in self.messages([name]):
            m = rec.msg
            yield unpack_centroids(m.data, fields=m.fields, point_step=int(m.point_step), width=int(m.width),
                                   height=int(m.height), is_bigendian=bool(m.is_bigendian),
                                   stamp_ns=stamp_ns(m), frame_id=m.header.frame_id)

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        return None

    def close(self) -> None:
        """Nothing to release: every iteration opens and closes its own file handle."""


def open_bag(path) -> BagReader:
    """Open a recording (``.mcap`` file or rosbag2 directory) for streaming.

    Raises
    ------
    RecordingError
        Missing path, not an MCAP file, a directory without MCAP files.

    Warns
    -----
    TruncatedRecordingWarning
        Once, when a file ends early, saying at which byte reading stops.
    """
    return BagReader(path)
