"""camera (or a driver's topics), centroid_node and recorder, for a robot with ROS 2 from apt.

    ros2 launch vps_centroid vps.launch.py                                  # synthetic camera
    ros2 launch vps_centroid vps.launch.py camera:=false \\
        image_topic:=/my_cam/image_raw camera_info_topic:=/my_cam/camera_info \\
        output:=run1.mcap estimator:=binary

Arguments: ``camera`` (start synthetic_camera, default true), ``preset`` (its video
configuration), ``image_topic`` / ``camera_info_topic`` (where the images come from: the
node's and the recorder's ``camera/*`` are remapped there), ``params_file`` (centroid_node's
parameters, default the shipped config/centroid_node.yaml), ``estimator``,
``camera_frame`` (the optical frame of the pose; empty: the image's frame_id), ``record``
(start the recorder, default true) and ``output`` (its .mcap file).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("vps_centroid")
    image = LaunchConfiguration("image_topic")
    info = LaunchConfiguration("camera_info_topic")
    remaps = [("camera/image_raw", image), ("camera/camera_info", info)]
    return LaunchDescription([
        DeclareLaunchArgument("camera", default_value="true", description="start synthetic_camera"),
        DeclareLaunchArgument("preset", default_value="camera_sync", description="synthetic_camera's preset"),
        DeclareLaunchArgument("image_topic", default_value="/camera/image_raw",
                              description="sensor_msgs/Image topic of the camera (a driver's)"),
        DeclareLaunchArgument("camera_info_topic", default_value="/camera/camera_info",
                              description="sensor_msgs/CameraInfo topic of the camera"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "centroid_node.yaml"),
                              description="centroid_node's parameters file"),
        DeclareLaunchArgument("estimator", default_value="weighted", description="binary | weighted | ellipse"),
        DeclareLaunchArgument("camera_frame", default_value="",
                              description="optical frame of the pose (empty: the image's frame_id)"),
        DeclareLaunchArgument("record", default_value="true", description="start the recorder"),
        DeclareLaunchArgument("output", default_value="vps_run.mcap", description="the recorder's .mcap file"),
        Node(package="vps_centroid", executable="synthetic_camera", name="synthetic_camera", output="screen",
             condition=IfCondition(LaunchConfiguration("camera")),
             parameters=[{"preset": LaunchConfiguration("preset")}], remappings=remaps),
        Node(package="vps_centroid", executable="centroid_node", name="centroid_node", output="screen",
             parameters=[LaunchConfiguration("params_file"),
                         {"estimator": LaunchConfiguration("estimator"),
                          "camera_frame": LaunchConfiguration("camera_frame")}],
             remappings=remaps),
        Node(package="vps_centroid", executable="recorder", name="recorder", output="screen",
             condition=IfCondition(LaunchConfiguration("record")),
             parameters=[{"output": LaunchConfiguration("output")}], remappings=remaps),
    ])
