<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>marsnav_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 nodes of marsnav: obstacle detector, motion command (policy, CBF safety
    filter, heading controller), command watchdog, and a built-in simulator standing in for
    Gazebo + ros_gz_bridge; launch files for Gazebo (Harmonic or Fortress) and for the built-in
    simulator.</description>
  <maintainer email="marsnav@example.com">marsnav</maintainer>
  <license>MIT</license>

  <!-- The nodes. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The launch files; ros_gz_sim and ros_gz_bridge for gazebo.launch.py only. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>ros_gz_sim</exec_depend>
  <exec_depend>ros_gz_bridge</exec_depend>
  <!-- The marsnav Python distribution itself has no rosdep key: `pip install .` at the
       repository root (numpy and PyYAML only), in the Python the nodes run with (docs/ROS.md). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
