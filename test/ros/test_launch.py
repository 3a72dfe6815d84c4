"""launch/vps.launch.py run by ``launch`` (ROS 2 from apt); skipped with the reason where it is
not installed. What it names is checked everywhere by test/test_launch_file.py."""
import importlib.util
from pathlib import Path

import pytest

LAUNCH = Path(__file__).resolve().parents[2] / "launch" / "vps.launch.py"


@pytest.mark.ros
@pytest.mark.slow
def test_launch_runs_camera_node_and_recorder(tmp_path):
    if importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None:
        pytest.skip("ros2 launch is not installed (no 'launch'/'launch_ros' wheels for a pip-installed ROS; "
                    "it comes with ROS 2 from apt)")
    import launch
    from launch.actions import IncludeLaunchDescription, TimerAction
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    out = tmp_path / "launched.mcap"
    ld = launch.LaunchDescription([
        IncludeLaunchDescription(PythonLaunchDescriptionSource(str(LAUNCH)),
                                 launch_arguments={"output": str(out), "preset": "ideal"}.items()),
        TimerAction(period=20.0, actions=[launch.actions.Shutdown(reason="test over")]),
    ])
    ls = launch.LaunchService()
    ls.include_launch_description(ld)
    assert ls.run() == 0
    from vps_analysis.bag import open_bag

    assert {"/camera/image_raw", "/centroids", "/pose"} <= set(open_bag(out).topics)
