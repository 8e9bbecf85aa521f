<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mill_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up: the shipped scenarios and part programs, and the millctl executable.</description>
  <maintainer email="maintainers@mill-motion.org">mill motion maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mill_bag</exec_depend>
  <exec_depend>mill_cli</exec_depend>
  <exec_depend>mill_graph</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
