"""ROS test helpers: a private context per test, a random domain id in 60-99."""
import os
import random
import warnings

import pytest

rclpy = pytest.importorskip("rclpy")

# rclpy's type-support import pulls lark, which imports the deprecated sre_parse; with
# filterwarnings=error that would fail the first test that creates a node. Import it once
# here with that one warning ignored.
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", r"module 'sre_\w+' is deprecated", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

os.environ.setdefault("AMENT_PREFIX_PATH", os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), ".venv"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Fast DDS reads its profile once per process, at the first participant: set the package's
# (shared memory, UDP on 127.0.0.1 only) before any test makes one, whichever test runs first
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", os.path.join(os.path.dirname(os.path.dirname(
    os.path.dirname(os.path.abspath(__file__)))), "config", "fastdds_shm.xml"))


@pytest.fixture
def domain_id():
    return random.SystemRandom().randint(60, 99)


@pytest.fixture
def context(domain_id):
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    yield ctx
    ctx.try_shutdown()



@pytest.fixture(scope="module")
def mcontext():
    """One context for a whole test module (nodes that take a while to set up), with the
    package's Fast DDS profile in force and a random domain id in 60-99."""
    from ros_helpers import use_package_profile
    use_package_profile()
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=random.SystemRandom().randint(60, 99))
    yield ctx
    ctx.try_shutdown()


@pytest.fixture(scope="session")
def install_prefix(tmp_path_factory):
    """``setup.py install`` into a prefix the way colcon's ament_python build does it
    (setup.cfg puts the console scripts in lib/vps_centroid), once for the session."""
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    base = tmp_path_factory.mktemp("colcon")
    (base / "egg").mkdir()
    cmd = [sys.executable, "setup.py", "-q", "egg_info", "--egg-base", str(base / "egg"), "build", "--build-base",
           str(base / "build"), "install", "--prefix", str(base / "install"), "--record", str(base / "record.txt"),
           "--single-version-externally-managed"]
    proc = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return base / "install"
