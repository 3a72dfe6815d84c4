"""Helpers of the ROS tests."""
import time


def spin_until(executor, predicate, timeout_s=10.0):
    """Spin until predicate() is true or the timeout passes; return predicate()."""
    end = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def use_package_profile():
    """Fast DDS reads FASTRTPS_DEFAULT_PROFILES_FILE once, when the process's first participant
    is made, and keeps it: set the package's profile before a module's first context so a
    later test of the profile (test_fastdds_profile.py) sees it in this pytest process too."""
    import os
    from pathlib import Path
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                          str(Path(__file__).resolve().parents[2] / "config" / "fastdds_shm.xml"))


def install_env(prefix, domain_id: int) -> dict:
    """The environment of a process started from the install ``prefix`` (its site-packages
    and ament index first), on ``domain_id``, LOCALHOST discovery, the default Fast DDS profile."""
    import os
    import sysconfig

    site = sysconfig.get_path("purelib", vars={"base": str(prefix), "platbase": str(prefix)})
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", PYTHONPATH=os.pathsep.join([site, os.environ.get("PYTHONPATH", "")]),
               AMENT_PREFIX_PATH=os.pathsep.join([str(prefix), os.environ.get("AMENT_PREFIX_PATH", "")]))
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    return env


def stop_in_order(running: dict, order=("synthetic_camera", "centroid_node", "recorder")) -> dict:
    """SIGINT the processes ``running`` (name -> Popen with stdout piped) in ``order``, as
    launch does on Ctrl-C: producers first, a second after the node so the recorder takes what is
    already in flight, the recorder last. Returns each process's output (killed after 20 s)."""
    import signal
    import subprocess

    for k in order:
        if k in running and running[k].poll() is None:
            running[k].send_signal(signal.SIGINT)
            if k == "centroid_node":
                time.sleep(1.0)
    outputs = {}
    for k, p in running.items():
        try:
            outputs[k] = p.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            p.kill()
            outputs[k] = p.communicate()[0]
    return outputs
