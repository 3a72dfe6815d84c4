"""The layering is a test: the core and the offline tool never import rclpy."""
import subprocess
import sys


def test_importing_core_and_analysis_leaves_rclpy_out():
    code = ("import sys, vps_centroid, vps_centroid.sim, vps_analysis, vps_analysis.cli;"
            "vps_analysis.cli.build_parser();"
            "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.') "
            "or m.split('.')[0].endswith('_msgs'));"
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
