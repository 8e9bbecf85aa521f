<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mill_graph</name>
  <version>0.1.0</version>
  <description>Running node graphs: the plan and its processes, the ROS environment, the one-process manager node, the DAQ emulator start, the path viewer.</description>
  <maintainer email="maintainers@mill-motion.org">mill motion maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mill_bag</exec_depend>
  <exec_depend>mill_common</exec_depend>
  <exec_depend>mill_control</exec_depend>
  <exec_depend>mill_live</exec_depend>
  <exec_depend>mill_plant</exec_depend>
  <exec_depend>mill_ros</exec_depend>
  <exec_depend>mill_sim</exec_depend>
  <exec_depend>mill_trajectory</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
