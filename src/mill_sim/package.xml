<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mill_sim</name>
  <version>0.1.0</version>
  <description>Simulation without ROS: scenario loading, the offline, batch and long-run loops, robust runs, the stability gate glue, metrics, part figures and reports.</description>
  <maintainer email="maintainers@mill-motion.org">mill motion maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mill_bag</exec_depend>
  <exec_depend>mill_common</exec_depend>
  <exec_depend>mill_control</exec_depend>
  <exec_depend>mill_plant</exec_depend>
  <exec_depend>mill_trajectory</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
