"""Stream rosbag2 MCAP recordings (this package's and ``ros2 bag record -s mcap``'s)
without rclpy and without loading them whole.

Inputs: a ``FILE.mcap``, or a rosbag2 directory (``metadata.yaml`` + ``*.mcap`` files,
read in the order metadata.yaml lists them). Messages are decoded by
``mcap-ros2-support`` (objects with the ROS field names; ``uint8[]`` as ``bytes``), except
that :meth:`BagReader.images` reads a little-endian ``sensor_msgs/Image`` in place: its
pixels are a view into the decompressed chunk, never copied.

A file without a valid footer and summary (the writer was killed, the copy was cut) is
read up to its last complete record: :attr:`BagReader.truncated` is set and one
:class:`TruncatedRecordingWarning` says where reading stops. A complete file without a
summary or chunk index (written so on purpose) is read by a scan, and is not truncated.

Integrity: every chunk is read by this module (not by the mcap library's iterator), and
before its records are used its declared lengths are checked against the file size, its
declared uncompressed size against :data:`MAX_CHUNK_BYTES`, and its CRC (when the writer
stored one, once per chunk) against the decompressed bytes. A damaged chunk raises
:class:`DamagedChunkError` naming its position (chunk k of n, byte offset, log-time span);
with ``salvage=True`` it is skipped instead, and :attr:`BagReader.notes` and one
:class:`IntegrityWarning` say how much was skipped (messages per topic, from the chunk's
message index, and bytes). A file whose chunks carry no CRC (CRCs switched off) is read
with a note saying damage cannot be detected. The summary's CRC is checked too; a damaged
summary is ignored (noted) and the file is read by a scan of its records.
"""
from __future__ import annotations

import heapq
import io
import itertools
import struct
import threading
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vps_centroid.errors import RecordingError

from .messages import unpack_centroids

__all__ = ["open_bag", "BagReader", "Record", "Frame", "TruncatedRecordingWarning", "IntegrityWarning",
           "DamagedChunkError", "IMAGE_TYPE", "COMPRESSED_IMAGE_TYPE", "CAMERA_INFO_TYPE", "POINTCLOUD2_TYPE", "MAX_CHUNK_BYTES"]

MAGIC = b"\x89MCAP0\r\n"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
POINTCLOUD2_TYPE = "sensor_msgs/msg/PointCloud2"
_OP_CHUNK, _OP_FOOTER, _OP_DATA_END = 0x06, 0x02, 0x0F
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_MESSAGE_INDEX = 0x03, 0x04, 0x05, 0x07
_HEAD = struct.Struct("<BQ")           # a record's opcode and length
_MSG = struct.Struct("<HIQQ")          # a message's channel id, sequence, log and publish time
#: largest uncompressed chunk read (bytes): rosbag2 and our writers use about 1 MiB; a
#: larger declared size is a damaged header (or a decompression bomb)
MAX_CHUNK_BYTES = 1 << 30


class TruncatedRecordingWarning(UserWarning):
    """A recording ends early; what precedes the cut is still read."""


class IntegrityWarning(UserWarning):
    """Something about a recording's integrity the user must know: chunks without CRCs
    (damage cannot be detected), a damaged summary, damaged chunks skipped (salvage)."""


class DamagedChunkError(RecordingError):
    """A chunk whose CRC, lengths or compression are wrong (rerun with salvage to skip it)."""


class _Damaged(Exception):
    """Internal: why one chunk cannot be used."""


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


@dataclass(frozen=True)
class _Channel:
    topic: str
    msgtype: str
    schema_id: int
    metadata: dict


_local = threading.local()

try:  # ISA-L's CRC-32 (the same zlib polynomial and result, ~3x faster with PCLMUL) when installed
    from isal.isal_zlib import crc32 as _crc32
except ImportError:  # pragma: no cover - depends on what is installed
    _crc32 = zlib.crc32


def _decompress(comp: str, data: memoryview, usize: int):
    """A chunk's records, decompressed once (zstd: one decompression context per thread,
    reused); the result's length must be the declared uncompressed size."""
    if comp == "zstd":
        dctx = getattr(_local, "zstd", None)
        if dctx is None:
            import zstandard

            dctx = _local.zstd = zstandard.ZstdDecompressor()
        raw = dctx.decompress(data, max_output_size=usize)
    elif comp == "lz4":
        import lz4.frame

        raw = lz4.frame.decompress(data)
    else:
        raw = data
    if len(raw) != usize:
        raise ValueError(f"decompressed to {len(raw)} bytes, the chunk declares {usize}")
    return raw


def _split_records(raw) -> list:
    """The records of a decompressed chunk, as the mcap library's ``breakup_chunk`` gives
    them (Schema, Channel, Message; other opcodes skipped), except that a Message's ``data``
    is a memoryview into ``raw``, not a copy."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Message, Schema

    mv = memoryview(raw)
    n = len(mv)
    out = []
    pos = 0
    unpack = _HEAD.unpack_from
    unpack_msg = _MSG.unpack_from
    while pos < n:
        op, length = unpack(mv, pos)
        body = pos + 9
        end = body + length
        if end > n:
            raise ValueError(f"a record at byte {pos} of the chunk declares {length} bytes, past its end ({n})")
        if op == _OP_MESSAGE:
            if length < 22:
                raise ValueError(f"a message record at byte {pos} of the chunk is {length} bytes long")
            cid, seq, log_time, pub_time = unpack_msg(mv, body)
            out.append(Message(channel_id=cid, sequence=seq, log_time=log_time, publish_time=pub_time,
                               data=mv[body + 22:end]))
        elif op in (_OP_SCHEMA, _OP_CHANNEL):
            stream = ReadDataStream(io.BytesIO(mv[body:end].tobytes()))
            out.append(Schema.read(stream) if op == _OP_SCHEMA else Channel.read(stream))
        pos = end
    return out


class _McapFile:
    """One MCAP file: summary when it has one, else a scan of what is complete."""

    def __init__(self, path: Path, *, salvage: bool = False, notes: list | None = None):
        self.path = path
        self.salvage = salvage
        self.notes = notes if notes is not None else []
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
        self._records_at: list = []       # scan: (opcode, position, length) of complete records
        self._chunk_numbers: dict[int, int] = {}
        self.chunks_without_crc = 0
        self.chunks = 0
        self.skipped: list[dict] = []
        self._seen_damage: set = set()
        self._open()
        if self.chunks and self.chunks_without_crc:
            what = "its" if self.chunks_without_crc == self.chunks else f"{self.chunks_without_crc} of its"
            # a note, not a warning: rosbags and others write such files on purpose
            self.notes.append(f"{path.name}: {what} {self.chunks} chunk(s) carry no CRC (written with CRCs "
                              "off): damage inside them cannot be detected")

    def _note(self, text: str) -> None:
        self.notes.append(text)
        warnings.warn(text, IntegrityWarning, stacklevel=4)

    # ---- opening ---------------------------------------------------------------------
    def _summary_crc_ok(self, f) -> bool:
        """True unless the footer's summary CRC is set and does not match."""
        f.seek(self.size - 8 - 29)
        foot = f.read(29)
        if len(foot) != 29 or foot[0] != _OP_FOOTER:
            return False
        summary_start, _, crc = struct.unpack("<QQI", foot[9:29])
        if crc == 0 or summary_start == 0:
            return True
        if not 8 <= summary_start < self.size - 8 - 29:
            return False
        f.seek(summary_start)
        data = f.read(self.size - 8 - 4 - summary_start)
        return zlib.crc32(data) == crc

    def _open(self) -> None:
        from mcap.reader import SeekingReader

        with open(self.path, "rb") as f:
            summary = None
            if self.size >= 8 + 37:
                f.seek(-8, io.SEEK_END)
                if f.read(8) == MAGIC:
                    if not self._summary_crc_ok(f):
                        self._note(f"{self.path.name}: the summary section fails its CRC (damaged): it is "
                                   "ignored and the file is read by a scan of its records")
                    else:
                        try:
                            f.seek(0)
                            summary = SeekingReader(f, record_size_limit=self.size).get_summary()
                        except Exception:  # noqa: BLE001 - a damaged summary is treated as no summary
                            summary = None
            if summary is not None and summary.chunk_indexes and summary.statistics is not None \
                    and self._index_fits(summary):
                self.summary = summary
                self.schemas = dict(summary.schemas)
                self.channels = {cid: _Channel(c.topic, _norm_type(summary.schemas[c.schema_id].name)
                                               if c.schema_id in summary.schemas else "", c.schema_id,
                                               dict(c.metadata))
                                 for cid, c in summary.channels.items()}
                self.message_count = int(summary.statistics.message_count)
                order = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
                self._chunk_numbers = {c.chunk_start_offset: n for n, c in enumerate(order)}
                self.chunks = len(order)
                for c in order:
                    f.seek(c.chunk_start_offset + 9 + 24)
                    crc = f.read(4)
                    self.chunks_without_crc += len(crc) == 4 and crc == b"\0\0\0\0"
                return
            self._scan(f)

    def _index_fits(self, summary) -> bool:
        """Every chunk index points inside the file (a damaged offset or length is a
        damaged summary: the file is then scanned)."""
        for c in summary.chunk_indexes:
            if not (8 <= c.chunk_start_offset and c.chunk_length >= 9 + 37
                    and c.chunk_start_offset + c.chunk_length <= self.size):
                self._note(f"{self.path.name}: the summary's chunk index points outside the file (chunk at "
                           f"byte {c.chunk_start_offset}, {c.chunk_length} bytes, file {self.size} bytes): "
                           "read by a scan of its records")
                return False
        return True

    def _scan(self, f) -> None:
        """Walk record headers (no decompression) to the end of the last complete record,
        then read schemas and channels from what is complete."""
        pos, chunks, last_end_ns, complete = 8, 0, None, False
        stop_note = ""
        while True:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = struct.unpack("<BQ", head)
            if op == 0:
                stop_note = f"a record at byte {pos} has opcode 0 (damaged)"
                break
            if pos + 9 + length > self.size:
                if length > self.size:
                    stop_note = (f"a record at byte {pos} declares {length} bytes, more than the whole file "
                                 f"({self.size} bytes): a damaged length")
                break
            if op == _OP_CHUNK:
                chunk_head = f.read(28)
                if len(chunk_head) == 28:
                    last_end_ns = struct.unpack("<QQQI", chunk_head)[1]
                    self.chunks_without_crc += struct.unpack("<QQQI", chunk_head)[3] == 0
                self._chunk_numbers[pos] = chunks
                chunks += 1
            if op in (_OP_CHUNK, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                self._records_at.append((op, pos, length))
            pos += 9 + length
            if op in (_OP_FOOTER, _OP_DATA_END):
                complete = True        # the data section ended: nothing is missing
                break
        self.chunks = chunks
        self.readable_bytes = pos
        for _ in self._records(upto=pos):
            pass  # fills schemas/channels
        if complete:
            return  # unindexed but complete (e.g. written without a summary)
        self.truncated = True
        pct = 100.0 * pos / max(self.size, 1)
        when = f", last chunk ends at log time {last_end_ns} ns" if last_end_ns is not None else ""
        self.stop_reason = (f"{self.path.name} is truncated (no valid footer/summary): reading stops at byte "
                            f"{pos} of {self.size} ({pct:.0f} %), after {chunks} complete chunk(s){when}"
                            + (f"; {stop_note}" if stop_note else ""))

    # ---- chunks ----------------------------------------------------------------------
    def _chunk_records(self, f, pos: int, expected_length: int | None = None):
        """(message_start_time, message_end_time, records) of the chunk at byte ``pos``;
        raises :class:`_Damaged` with the reason."""
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            raise _Damaged("the file ends inside it")
        op, length = struct.unpack("<BQ", head)
        if op != _OP_CHUNK:
            raise _Damaged(f"no chunk record there (opcode {op:#04x})")
        if expected_length is not None and 9 + length != expected_length:
            raise _Damaged(f"its length field says {length} bytes, the index {expected_length - 9}")
        if pos + 9 + length > self.size or length < 40:
            raise _Damaged(f"it declares {length} bytes, beyond the file's {self.size} bytes")
        body = f.read(length)
        start, end, usize, crc, clen = struct.unpack_from("<QQQII", body, 0)
        if clen > 32 or 32 + clen + 8 > length:
            raise _Damaged(f"its compression name declares {clen} bytes")
        try:
            comp = body[32:32 + clen].decode("ascii")
        except UnicodeDecodeError:
            raise _Damaged("its compression name is not text") from None
        (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
        if 32 + clen + 8 + dlen > length:
            raise _Damaged(f"its data declares {dlen} bytes, more than the record holds")
        if comp not in ("", "zstd", "lz4"):
            raise _Damaged(f"unknown compression {comp[:16]!r}")
        if usize > MAX_CHUNK_BYTES:
            raise _Damaged(f"it declares {usize} uncompressed bytes, more than {MAX_CHUNK_BYTES}")
        data = memoryview(body)[40 + clen:40 + clen + dlen]      # no copy of the compressed bytes
        if comp == "" and dlen != usize:
            raise _Damaged(f"uncompressed chunk of {dlen} bytes declares {usize}")
        try:
            raw = _decompress(comp, data, usize)
        except Exception as err:  # noqa: BLE001 - bad compressed data
            raise _Damaged(f"unreadable content ({type(err).__name__}: {str(err)[:100]})") from None
        if crc != 0:                        # once per chunk, over the decompressed bytes (MCAP's definition)
            got = _crc32(raw)
            if got != crc:
                raise _Damaged(f"CRC mismatch (stored {crc:#010x}, computed {got:#010x})")
        try:
            records = _split_records(raw)
        except Exception as err:  # noqa: BLE001 - bad records inside a chunk whose CRC is off or matches
            raise _Damaged(f"unreadable content ({type(err).__name__}: {str(err)[:100]})") from None
        return start, end, records

    def _message_index_counts(self, f, ci) -> dict:
        """{topic: messages} of a chunk from its message index records ({} when unreadable)."""
        out = {}
        try:
            for cid, off in ci.message_index_offsets.items():
                f.seek(off)
                head = f.read(15)
                op, _length, ch, nbytes = struct.unpack("<BQHI", head)
                if op != _OP_MESSAGE_INDEX or ch != cid:
                    return {}
                topic = self.channels[cid].topic if cid in self.channels else f"channel {cid}"
                out[topic] = out.get(topic, 0) + nbytes // 16
        except (struct.error, OSError):
            return {}
        return out

    def _damaged(self, f, pos: int, why: str, ci=None) -> None:
        """A damaged chunk: raise, or (salvage) note what is skipped and go on."""
        n = self._chunk_numbers.get(pos)
        where = f"chunk {n + 1} of {self.chunks}" if n is not None else "a chunk"
        span = ""
        if ci is not None:
            t0 = min(c.message_start_time for c in self.summary.chunk_indexes)
            span = (f", log time {(ci.message_start_time - t0) * 1e-9:.3f} to "
                    f"{(ci.message_end_time - t0) * 1e-9:.3f} s from the file's start")
        text = f"{self.path.name}: damaged {where} at byte {pos}{span}: {why}"
        if not self.salvage:
            raise DamagedChunkError(text + "; the analysis stops (--salvage skips damaged chunks)")
        counts = self._message_index_counts(f, ci) if ci is not None else {}
        length = ci.chunk_length if ci is not None else None
        lost = (f"{sum(counts.values())} message(s) (" + ", ".join(f"{t} {c}" for t, c in sorted(counts.items()))
                + ")") if counts else "its messages (count unknown)"
        self.skipped.append({"file": self.path.name, "chunk": None if n is None else n + 1, "byte": pos,
                             "bytes": length, "messages": counts, "reason": why})
        self._note(f"{text}; skipped {lost}" + (f", {length} bytes" if length else ""))

    def _records(self, upto: int, channel_filter=None):
        """Stream mcap Message records (and fill schemas/channels) of the complete records
        found by the scan, in file order."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Message, Schema

        with open(self.path, "rb") as f:
            for op, pos, length in self._records_at:
                if pos + 9 + length > upto:
                    break
                if op == _OP_CHUNK:
                    try:
                        _, _, records = self._chunk_records(f, pos)
                    except _Damaged as d:
                        key = ("scan", pos)
                        if key in self._seen_damage:
                            continue
                        self._seen_damage.add(key)
                        self._damaged(f, pos, str(d))
                        continue
                else:
                    f.seek(pos + 9)
                    body = f.read(length)
                    try:
                        stream = ReadDataStream(io.BytesIO(body))
                        rec = (Schema.read(stream) if op == _OP_SCHEMA else Channel.read(stream)
                               if op == _OP_CHANNEL else Message.read(stream, length))
                    except Exception as err:  # noqa: BLE001 - a damaged record outside chunks
                        raise RecordingError(f"{self.path.name}: damaged record at byte {pos}: "
                                             f"{type(err).__name__}") from None
                    records = [rec]
                for rec in records:
                    if isinstance(rec, Schema):
                        self.schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        name = self.schemas[rec.schema_id].name if rec.schema_id in self.schemas else ""
                        self.channels[rec.id] = _Channel(rec.topic, _norm_type(name), rec.schema_id,
                                                         dict(rec.metadata))
                    elif isinstance(rec, Message):
                        if channel_filter is None or rec.channel_id in channel_filter:
                            yield rec

    def messages(self, channel_ids, start_ns=None, stop_ns=None):
        """Yield mcap Message records of the channels, in log-time order when indexed
        (ties: file order, as the mcap library orders them); with ``start_ns`` / ``stop_ns``
        (indexed files only) those with ``start_ns <= log_time < stop_ns``, chunks outside
        that span not read."""
        if self.summary is None:
            if start_ns is not None or stop_ns is not None:
                raise ValueError("a log-time span needs an indexed file")
            yield from self._records(self.readable_bytes, channel_ids)
            return
        lo = -1 if start_ns is None else int(start_ns)
        hi = 1 << 64 if stop_ns is None else int(stop_ns)
        wanted = set(channel_ids)
        tie = itertools.count()
        heap = []
        for ci in self.summary.chunk_indexes:
            if ci.message_end_time < lo or ci.message_start_time >= hi:
                continue
            if not ci.message_index_offsets or wanted & set(ci.message_index_offsets):
                heapq.heappush(heap, (ci.message_start_time, ci.chunk_start_offset, -1, next(tie), ci))
        from mcap.records import Message

        with open(self.path, "rb") as f:
            while heap:
                _, off, idx, _, item = heapq.heappop(heap)
                if idx >= 0:
                    yield item
                    continue
                try:
                    _, _, records = self._chunk_records(f, off, item.chunk_length)
                except _Damaged as d:
                    if ("index", off) not in self._seen_damage:
                        self._seen_damage.add(("index", off))
                        self._damaged(f, off, str(d), item)
                    continue
                for i, rec in enumerate(records):
                    if isinstance(rec, Message) and rec.channel_id in wanted and lo <= rec.log_time < hi:
                        heapq.heappush(heap, (rec.log_time, off, i, next(tie), rec))


class _Stamp:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class _ImageView:
    """A sensor_msgs/Image read in place: the fields :meth:`BagReader.images` uses, ``data``
    a memoryview into the chunk."""

    __slots__ = ("header", "height", "width", "encoding", "is_bigendian", "step", "data")


_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_HW = struct.Struct("<II")


def _cdr_string(mv, off: int, n: int):
    """(text, offset after it) of a CDR string at ``off`` (4-aligned from the body), as
    mcap-ros2-support reads it (the length counts the terminating NUL); None when it does
    not fit."""
    off += (-(off - 4)) % 4
    if off + 4 > n:
        return None
    (k,) = _U32.unpack_from(mv, off)
    off += 4
    if off + k > n:
        return None
    text = str(mv[off:off + k - 1], "utf-8") if k > 1 else ""
    return text, off + k


def _image_in_place(data) -> _ImageView | None:
    """A little-endian (XCDR1) sensor_msgs/Image, its ``data`` not copied; None for any
    other encapsulation or a message that does not parse exactly so (the library then
    decodes it and says what is wrong). Written by hand because mcap-ros2-support copies
    ``uint8[]`` fields (and cannot read a memoryview's strings): the layout is fixed by
    sensor_msgs/Image and this reader is tested against the library's on the same bytes."""
    mv = memoryview(data)
    n = len(mv)
    if n < 24 or mv[0] != 0 or mv[1] != 1:
        return None
    try:
        sec, nsec = _STAMP.unpack_from(mv, 4)
        got = _cdr_string(mv, 12, n)
        if got is None:
            return None
        frame_id, off = got
        off += (-(off - 4)) % 4
        if off + 8 > n:
            return None
        height, width = _HW.unpack_from(mv, off)
        got = _cdr_string(mv, off + 8, n)
        if got is None:
            return None
        encoding, off = got
        if off + 1 > n:
            return None
        big = mv[off]
        off += 1
        off += (-(off - 4)) % 4
        if off + 8 > n:
            return None
        (step,) = _U32.unpack_from(mv, off)
        (k,) = _U32.unpack_from(mv, off + 4)
        off += 8
        if off + k > n:
            return None
    except UnicodeDecodeError:
        return None
    m = _ImageView()
    m.header = _Header(_Stamp(sec, nsec), frame_id)
    m.height, m.width, m.encoding, m.is_bigendian, m.step = height, width, encoding, big != 0, step
    m.data = mv[off:off + k]
    return m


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

    def __init__(self, path, *, salvage: bool = False):
        self.path = Path(path)
        self.salvage = bool(salvage)
        #: integrity notes, one line each (chunks without CRCs, damaged summary, chunks skipped)
        self.notes: list[str] = []
        if not self.path.exists():
            raise RecordingError(f"recording {self.path} does not exist")
        self._files = [_McapFile(p, salvage=self.salvage, notes=self.notes) for p in self._file_list()]
        self.truncated = any(f.truncated for f in self._files)
        self.stop_reason = "; ".join(f.stop_reason for f in self._files if f.truncated)
        if self.truncated:
            warnings.warn(self.stop_reason, TruncatedRecordingWarning, stacklevel=3)
        self._decoders: dict = {}

    @property
    def skipped(self) -> list[dict]:
        """Damaged chunks skipped so far (salvage): file, chunk number, byte, bytes,
        messages per topic, reason."""
        return [s for f in self._files for s in f.skipped]

    def _file_list(self) -> list[Path]:
        if self.path.is_file():
            return [self.path]
        if not self.path.is_dir():
            raise RecordingError(f"recording {self.path} is neither a file nor a directory")
        meta = self.path / "metadata.yaml"
        if meta.exists():
            files = self._files_from_metadata(meta)
            files = [p for p in files if p.exists()] or sorted(self.path.glob("*.mcap"))
        else:
            files = sorted(self.path.glob("*.mcap"))
        files = [p for p in files if p.is_file()]
        if not files:
            raise RecordingError(f"{self.path} is a directory without .mcap files")
        return files

    def _files_from_metadata(self, meta: Path) -> list[Path]:
        """The files a rosbag2 ``metadata.yaml`` lists, each checked to be a plain relative
        name inside the bag directory (no ``..``, no absolute path, no link out of it)."""
        from vps_centroid.safeio import load_yaml_file, short_repr

        doc = load_yaml_file(meta, "rosbag2 metadata", RecordingError)
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            got = "nothing" if doc is None else short_repr(doc) if not isinstance(doc, dict) else \
                f"keys {short_repr(sorted(map(str, doc))[:5])}"
            raise RecordingError(f"{meta} is not rosbag2 metadata: expected a mapping with "
                                 f"'rosbag2_bagfile_information', got {got}")
        storage = info.get("storage_identifier", "mcap")
        if storage != "mcap":
            raise RecordingError(f"{self.path} uses storage {short_repr(storage)}; only mcap "
                                 "is read (convert it with `ros2 bag convert`)")
        rel = info.get("relative_file_paths", [])
        if rel is None:
            rel = []
        if not isinstance(rel, list) or not all(isinstance(p, str) and p for p in rel):
            raise RecordingError(f"{meta}: relative_file_paths must be a list of file names, got {short_repr(rel)}")
        root = self.path.resolve()
        files = []
        for name in rel:
            p = Path(name)
            target = (self.path / p).resolve()
            if p.is_absolute() or ".." in p.parts or (target != root and root not in target.parents):
                raise RecordingError(f"{meta}: relative_file_paths entry {short_repr(name)} points outside "
                                     f"the bag directory: refused")
            if p.suffix != ".mcap":
                raise RecordingError(f"{self.path} lists non-MCAP files {short_repr(name)}")
            files.append(self.path / p)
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

    def messages(self, topics=None, *, start_ns=None, stop_ns=None):
        """Yield :class:`Record` (topic, log_time_ns, decoded msg, msgtype), file by file,
        in log-time order within an indexed file and in file order within a truncated one.

        ``topics`` : iterable of names (with or without the leading ``/``) or None for all.
        ``start_ns``, ``stop_ns`` : only log times in [start_ns, stop_ns) (indexed files).
        """
        for f, ch, msg in self._raw(topics, start_ns, stop_ns):
            yield Record(ch.topic, int(msg.log_time), self._decode(f, ch, msg, bytes(msg.data)), ch.msgtype)

    def _raw(self, topics, start_ns, stop_ns):
        """(file, channel, mcap Message) of :meth:`messages`, undecoded (``data`` is a
        memoryview into its chunk)."""
        wanted = None if topics is None else {self._resolve(t) for t in ([topics] if isinstance(topics, str)
                                                                         else topics)}
        for f in self._files:
            ids = {cid for cid, ch in f.channels.items() if wanted is None or ch.topic in wanted}
            if not ids and f.summary is not None:
                continue
            span = {} if start_ns is None and stop_ns is None else {"start_ns": start_ns, "stop_ns": stop_ns}
            for msg in f.messages(ids if f.summary is not None or wanted is not None else None, **span):
                ch = f.channels.get(msg.channel_id)
                if ch is None or (wanted is not None and ch.topic not in wanted):
                    continue
                yield f, ch, msg

    def _decode(self, f: _McapFile, ch: _Channel, msg, data):
        """``data`` (the message's CDR bytes) decoded by mcap-ros2-support."""
        try:
            return self._decoder(f, ch.schema_id)(data)
        except RecordingError:
            raise
        except Exception as err:  # noqa: BLE001 - bad CDR in the file
            raise RecordingError(f"{f.path.name}: cannot decode a {ch.msgtype} on {ch.topic} at "
                                 f"log time {msg.log_time}: {err}") from None

    def images(self, topic: str | None = None, *, start_ns=None, stop_ns=None):
        """Yield :class:`Frame` of the image topic (found by type unless given; a recording with
        only ``sensor_msgs/CompressedImage`` (jpeg, png) is read from that, decoded by OpenCV).

        Frames whose encoding, size or step the package refuses raise
        :class:`~vps_centroid.errors.InvalidImageError` naming the fault.
        """
        from vps_centroid.errors import InvalidImageError
        from vps_centroid.image import image_from_buffer, image_from_compressed
        from vps_centroid.safeio import short_repr

        if topic is None and IMAGE_TYPE not in self.topics.values() and COMPRESSED_IMAGE_TYPE in self.topics.values():
            name = self.topic_of_type(COMPRESSED_IMAGE_TYPE)       # only compressed images recorded
        else:
            name = self.topic_of_type(IMAGE_TYPE, topic)
        compressed = self.topics.get(name) == COMPRESSED_IMAGE_TYPE
        for f, ch, raw in self._raw([name], start_ns, stop_ns):
            # a little-endian CDR Image is read in place (its pixels stay in the chunk's
            # buffer, no copy); anything else by mcap-ros2-support
            m = None if compressed or ch.msgtype != IMAGE_TYPE else _image_in_place(raw.data)
            if m is None:
                m = self._decode(f, ch, raw, bytes(raw.data))
            log_ns = int(raw.log_time)
            try:
                if compressed:
                    img = image_from_compressed(m.data, str(m.format))
                else:
                    img = image_from_buffer(m.data, width=int(m.width), height=int(m.height), encoding=m.encoding,
                                            step=int(m.step), is_bigendian=bool(m.is_bigendian))
            except InvalidImageError as exc:
                raise InvalidImageError(
                    f"{self.path.name}: the message on {name} at log time {log_ns} ns is not an image "
                    f"the package reads ({short_repr(str(exc), 160)[1:-1]}): a damaged message, or a message "
                    "of another type on this channel") from None
            yield Frame(stamp_ns(m), log_ns, img, m.header.frame_id)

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


def open_bag(path, *, salvage: bool = False) -> BagReader:
    """Open a recording (``.mcap`` file or rosbag2 directory) for streaming.

    ``salvage``: skip damaged chunks (noted in :attr:`BagReader.notes`, warned once each)
    instead of raising :class:`DamagedChunkError`.

    Raises
    ------
    RecordingError
        Missing path, not an MCAP file, a directory without MCAP files.

    Warns
    -----
    TruncatedRecordingWarning
        Once, when a file ends early, saying at which byte reading stops.
    IntegrityWarning
        Chunks without CRCs, a damaged summary, each damaged chunk skipped (salvage).
    """
    return BagReader(path, salvage=salvage)
