<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cosam_description</name>
  <version>0.1.0</version>
  <description>
    The three-fingered hand (four joints a finger) and its scenes, described once in MJCF and
    loaded by MuJoCo and Pinocchio alike.
  </description>
  <maintainer email="cosam2@example.org">CoSAM2 developers</maintainer>
  <license>Apache-2.0</license>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
