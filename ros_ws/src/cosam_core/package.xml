<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cosam_core</name>
  <version>0.1.0</version>
  <description>
    The mechanics of CoSAM2 (grasp map, hand Jacobian, friction cones, grasp force
    optimisation, contact kinematics, SE(3) screws) as a ROS-free Python library.
  </description>
  <maintainer email="cosam2@example.org">CoSAM2 developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>cosam_description</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
