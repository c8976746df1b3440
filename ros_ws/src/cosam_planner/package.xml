<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cosam_planner</name>
  <version>0.1.0</version>
  <description>
    The dextrous manipulation planner of the paper's section 3: feasible paths c(t) = (g_po,
    eta, theta, F) to a goal object pose (Definitions 1-2, Problem 3), around obstacles, offered
    as the Manipulate action and published as the latched GraspPath the controller follows.
  </description>
  <maintainer email="cosam2@example.org">CoSAM2 developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>cosam_msgs</exec_depend>
  <exec_depend>cosam_ros</exec_depend>
  <exec_depend>cosam_core</exec_depend>
  <exec_depend>cosam_description</exec_depend>
  <exec_depend>cosam_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
