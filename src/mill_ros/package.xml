<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mill_ros</name>
  <version>0.1.0</version>
  <description>The thin ROS 2 layer between the ROS-free cores and the nodes: QoS, message conversion, declared parameters, spinning.</description>
  <maintainer email="maintainers@mill-motion.org">mill motion maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mill_common</exec_depend>
  <exec_depend>mill_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
