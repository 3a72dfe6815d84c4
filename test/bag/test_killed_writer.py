"""A BagWriter killed with SIGKILL (a real kill of a child process) leaves a complete,
summary-less MCAP: three independent readers (rosbags, mcap's seeking and streaming
readers) and ours open it and find exactly the messages flushed before the kill."""
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

CHILD = textwrap.dedent("""
    import sys, time
    from vps_centroid.bagio.writer import BagWriter
    from vps_centroid.bagio.types import typestore
    String = typestore().types["std_msgs/msg/String"]
    w = BagWriter(sys.argv[1])
    w.add_topic("/chatter", "std_msgs/msg/String")
    n = 0
    for burst in range(int(sys.argv[2])):
        for _ in range(25):
            w.write("/chatter", 1_000_000_000 + n, String(data=str(n)))
            n += 1
        w.flush()
    print(n, flush=True)                       # everything up to here is flushed
    for _ in range(7):                         # written, never flushed
        w.write("/chatter", 1_000_000_000 + n, String(data=str(n)))
        n += 1
    time.sleep(60)
""")


def _killed_file(tmp_path: Path, bursts: int) -> tuple[Path, int]:
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(bursts)], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        flushed = int(line)
        time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=20)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    return out, flushed


@pytest.mark.parametrize("bursts", [0, 1, 4])
def test_sigkill_leaves_a_file_every_reader_opens_with_every_flushed_message(tmp_path, bursts):
    from mcap.reader import NonSeekingReader, make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from vps_analysis.bag import open_bag

    out, flushed = _killed_file(tmp_path, bursts)
    assert flushed == 25 * bursts
    want = [str(k) for k in range(flushed)]
    store = get_typestore(Stores.ROS2_JAZZY)
    # rosbags: needs the footer and the closing magic (it refused a cut file: "File end magic
    # is invalid"); with a summary-less footer it scans the records
    with AnyReader([out], default_typestore=store) as reader:
        got = [reader.deserialize(raw, con.msgtype).data for con, _, raw in reader.messages()]
        assert reader.message_count == flushed
    assert got == want
    # mcap's seeking reader (refused a cut file: RecordLengthLimitExceeded): no summary, so it
    # reads the records in order; the streaming reader, CRCs checked
    with open(out, "rb") as f:
        got = [store.deserialize_cdr(m.data, "std_msgs/msg/String").data for _, _, m in make_reader(f).iter_messages()]
    assert got == want
    with open(out, "rb") as f:
        got = [store.deserialize_cdr(m.data, "std_msgs/msg/String").data
               for _, _, m in NonSeekingReader(f, validate_crcs=True).iter_messages()]
    assert got == want
    # ours: the data section ends (DataEnd), so nothing is missing and nothing is said
    bag = open_bag(out)
    assert not bag.truncated
    assert [r.msg.data for r in bag.messages()] == want


def test_a_closed_file_is_what_it_was_without_trailers(tmp_path):
    """The trailer never survives close(): the file ends in the summary's footer, and its
    length is the committed length (no stale trailer bytes after it)."""
    from mcap.reader import make_reader

    from vps_centroid.bagio.types import typestore
    from vps_centroid.bagio.writer import _TRAILER, BagWriter

    string = typestore().types["std_msgs/msg/String"]
    out = tmp_path / "closed.mcap"
    with BagWriter(out, chunk_size=200) as w:
        w.add_topic("/chatter", "std_msgs/msg/String")
        for n in range(50):
            w.write("/chatter", 1_000 + n, string(data=str(n)))
    data = out.read_bytes()
    assert _TRAILER not in data
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 5
        assert sum(summary.statistics.channel_message_counts.values()) == 50
