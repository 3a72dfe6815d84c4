"""ROS 2 shells over the core: the only subpackage that imports rclpy and *_msgs.

Modules: ``convert`` (pure message <-> array functions), ``recorder`` (MCAP recorder
node); nodes are started with ``ros2 run vps_centroid NAME`` or the console scripts.
"""
