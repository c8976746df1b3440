<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cosam_controller</name>
  <version>0.1.0</version>
  <description>
    The CoSAM2 controller (paper section 4, figure 5): object motion generator (eq. 12),
    contact motion generator (eq. 13), grasp force optimiser (Problem 2) and compliant motion
    control with inverse kinematics (eq. 9, 14, 15), one node per block.
  </description>
  <maintainer email="cosam2@example.org">CoSAM2 developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>cosam_msgs</exec_depend>
  <exec_depend>cosam_ros</exec_depend>
  <exec_depend>cosam_core</exec_depend>
  <exec_depend>cosam_description</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
