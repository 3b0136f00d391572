<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>msbs_ros_common</name>
  <version>0.1.0</version>
  <description>ROS 2 glue shared by the msbs nodes: ROS environment defaults (domain, discovery, Fast DDS profile), graph QoS and the node main() pattern.</description>
  <maintainer email="msbs-maintainers@msbs-project.org">msbs maintainers</maintainer>
  <license>Apache-2.0</license>


  <exec_depend>rclpy</exec_depend>
  <exec_depend>msbs_core</exec_depend>
  <exec_depend>msbs_interfaces</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
