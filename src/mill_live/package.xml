<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mill_live</name>
  <version>0.1.0</version>
  <description>A live view of a run in Foxglove: the contract topics and the planned path over the Foxglove WebSocket protocol.</description>
  <maintainer email="maintainers@mill-motion.org">mill motion maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mill_bag</exec_depend>
  <exec_depend>mill_common</exec_depend>
  <exec_depend>mill_ros</exec_depend>
  <exec_depend>mill_trajectory</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
