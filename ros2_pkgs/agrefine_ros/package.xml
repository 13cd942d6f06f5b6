<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>agrefine_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 nodes for agrefine: one node per subsystem, a coordinator, the simulator of the plant, a recorder, a launcher and a topic tool.</description>
  <maintainer email="dev@agrefine.invalid">agrefine developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>agrefine</exec_depend>
  <!-- the building problems' plant model (config/*.yaml: agrefine_sim.building) -->
  <exec_depend>agrefine_sim</exec_depend>
  <exec_depend>agrefine_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags is not packaged by the distributions: rosdep's pip key -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
