<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>geo_dmp_ros</name>
  <version>0.1.0</version>
  <description>
    Learning-from-demonstration robotic grinding: free-form surface, force and orientation
    fields from demonstrations, arc-length DMPs for position, geodesic-length DMPs for
    orientation, force on the same phase; a 1 kHz DMP stepper, a 125 Hz impedance controller
    and a MuJoCo KUKA LBR iiwa 14 cell.
  </description>
  <maintainer email="dev@geo-dmp-ros.invalid">geo_dmp_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-imageio</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
