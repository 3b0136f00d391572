<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>msbs_analysis</name>
  <version>0.1.0</version>
  <description>Offline analysis of recorded msbs bags: metrics per strategy segment, balance estimate, report with plots.</description>
  <maintainer email="msbs-maintainers@msbs-project.org">msbs maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>msbs_core</exec_depend>
  <exec_depend>msbs_ros_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags (PyPI, requirements/requirements.in): bag reading -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- tests write bags from src/msbs_interfaces/msg with rosbags; no ROS process -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
