"""config/fastdds_shm.xml: 1080p frames pass between processes, and every UDP socket the
participants bind is on 127.0.0.1 (the profile replaces what LOCALHOST discovery sets up)."""
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
PROFILE = Path(__file__).resolve().parents[2] / "config" / "fastdds_shm.xml"


def udp_bindings(pid: int) -> list[tuple[str, int]]:
    """(address, port) of the UDP sockets process ``pid`` holds, from /proc (Linux)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for line in Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]:
        cols = line.split()
        if cols[9] in inodes:
            hex_addr, hex_port = cols[1].split(":")
            addr = ".".join(str(b) for b in reversed(bytes.fromhex(hex_addr)))
            out.append((addr, int(hex_port, 16)))
    return out


def rtps_ports(bindings, domain_id):
    """Bindings inside the RTPS port range of the domain (7400 + 250 d .. + 250)."""
    base = 7400 + 250 * domain_id
    return [(a, p) for a, p in bindings if base <= p < base + 250]


@pytest.mark.skipif(not Path("/proc/self/net/udp").exists(), reason="needs Linux /proc")
def test_profile_carries_1080p_frames_and_binds_rtps_ports_on_loopback_only(domain_id, tmp_path, monkeypatch):
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    out = tmp_path / "hd.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "vps_centroid.ros.recorder", "--ros-args", "-p", f"output:={out}",
         "-p", "topics:=[camera/image_raw]", "-p", "discovery_period_s:=0.1"],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("hd_camera", context=ctx)
    pub = node.create_publisher(Image, "camera/image_raw", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, (1080, 1920), dtype=np.uint8) for _ in range(4)]
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 20.0), "recorder never subscribed"
        for i, f in enumerate(frames):
            pub.publish(convert.image_msg_from_gray(f, 10 + i))
            ex.spin_once(timeout_sec=0.05)
        spin_until(ex, lambda: False, 1.0)
        mine = rtps_ports(udp_bindings(os.getpid()), domain_id)
        theirs = rtps_ports(udp_bindings(proc.pid), domain_id)
        proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    assert proc.returncode == 0, text
    assert mine and theirs, (mine, theirs)
    assert {a for a, _ in mine + theirs} == {"127.0.0.1"}
    got = list(open_bag(out).images())
    assert [g.stamp_ns for g in got] == [10, 11, 12, 13]
    np.testing.assert_array_equal(got[3].image, frames[3])


@pytest.mark.skipif(not Path("/proc/self/net/udp").exists(), reason="needs Linux /proc")
def test_without_the_profile_the_default_transports_listen_on_all_interfaces(domain_id, tmp_path):
    """The contrast that makes the previous test meaningful (in a fresh process: Fast DDS
    keeps a loaded profile for the life of the process)."""
    env = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    env["ROS_DOMAIN_ID"] = str(domain_id)
    code = ("import rclpy, time; rclpy.init(); n = rclpy.create_node('plain'); print('up', flush=True); "
            "time.sleep(30)")
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        ports = rtps_ports(udp_bindings(proc.pid), domain_id)
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    assert "0.0.0.0" in {a for a, _ in ports}
