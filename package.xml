<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>deorbit_guidance</name>
  <version>0.1.0</version>
  <description>Autonomous optimal finite-thrust deorbit guidance (Baldwin 2010) for ROS 2: guidance node and simulated plant.</description>
  <maintainer email="deorbit@example.com">deorbit guidance team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>deorbit_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
