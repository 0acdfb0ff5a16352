<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mo2mo_ros</name>
  <version>0.1.0</version>
  <description>
    Non-expert to expert motion translation (Tanaka and Katsura) on a ROS 2 motion-copying system:
    MuJoCo leader/follower robots, 4-channel bilateral control, MCAP demonstration recording and a
    1-D Pix2Pix GAN translation service.
  </description>
  <maintainer email="maintainers@mo2mo-ros.org">mo2mo_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys resolve against rosdep's base.yaml and python.yaml or are Jazzy packages: checked,
       with every import of mo2mo_ros/ and test/, by test/test_rosdep_keys.py. -->
  <depend>rclpy</depend>
  <depend>mo2mo_msgs</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>geometry_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>tf2_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>rcl_interfaces</depend>
  <depend>action_msgs</depend>
  <depend>unique_identifier_msgs</depend>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>svgpathtools-pip</exec_depend>
  <!-- pip-only: mcap, safetensors, dtaidistance, kanjivg, foxglove-sdk
       No rosdep key exists for these: install them with pip, pinned in requirements.txt. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
