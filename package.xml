<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tail_buffet_ros</name>
  <version>0.1.0</version>
  <description>
    Software-in-the-loop suite for active buffeting alleviation of an aircraft vertical tail with
    bonded piezoelectric actuators: FE model with piezo patches, doublet-lattice aerodynamics with a
    minimum-state approximation, POD buffet loads, output-feedback controllers, ROS 2 nodes.
  </description>
  <maintainer email="maintainers@tail-buffet-ros.invalid">tail_buffet_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- scikit-fem, panelaero, python-control, slycot, mcap and mcap-ros2-support have no rosdep
       keys: they install from requirements.txt (pip). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
