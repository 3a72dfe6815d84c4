"""Helpers of the ROS tests."""
import time


def spin_until(executor, predicate, timeout_s=10.0):
    """Spin until predicate() is true or the timeout passes; return predicate()."""
    end = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return predicate()
