<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vps_centroid</name>
  <version>0.1.0</version>
  <description>
    Sub-pixel location of circular target features, target pose with honest covariance,
    and offline analysis of camera-chain accuracy (jitter, averaging, error budgets,
    sim-to-real gap diagnosis), after "Accuracy of Locating Circular Features Using
    Machine Vision".
  </description>
  <maintainer email="dev@vps-centroid.invalid">vps_centroid developers</maintainer>
  <license>Apache-2.0</license>

  <!-- the nodes (rclpy shells) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- target_transform is also broadcast on /tf where tf2_ros imports -->
  <exec_depend>tf2_ros</exec_depend>
  <!-- launch/vps.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- the core and the offline tool (rosdep keys); pip-only ones (mcap, mcap-ros2-support,
       rosbags, AllanTools, pyarrow) are listed in README.md, "On a robot" -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-statsmodels</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
