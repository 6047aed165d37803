<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tentacle_bringup</name>
  <version>0.1.0</version>
  <description>Configuration, launch file and the tentacle command (demo, bag tools) of the tentacle stack.</description>
  <maintainer email="maintainers@tentacle-stack.invalid">tentacle stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tentacle_msgs_py</exec_depend>
  <exec_depend>tentacle_sim</exec_depend>
  <exec_depend>tentacle_driver</exec_depend>
  <exec_depend>tentacle_controller</exec_depend>
  <exec_depend>tentacle_bag</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
