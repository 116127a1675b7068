<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehafdi_common</name>
  <version>0.1.0</version>
  <description>The ROS contract of EHA-FDI shared by its node packages: topic names, QoS profiles, parameter tables, diagnostics publishing and the node runner.</description>
  <maintainer email="team@ehafdi.dev">EHA-FDI team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
