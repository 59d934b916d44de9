<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>more_ros</name>
  <version>0.1.0</version>
  <description>MoRE quadruped vision-language-action model on a MuJoCo Unitree Go2: simulation, gait controller, VLA inference, rosbag2 datasets and offline-RL training.</description>
  <maintainer email="dev@more-ros.invalid">more_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the nodes, the CLI and launch/more_ros.launch.py import -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python libraries (setup.py install_requires), by rosdep key -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-imageio</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-transformers-pip</exec_depend>
  <exec_depend>python3-tensorboard-pip</exec_depend>
  <!-- pip-only libraries without a key in rosdistro's rosdep/python.yaml yet: `rosdep install`
       needs a local rosdep source for them, or skips them with
       skip-keys "python3-pyarrow-pip python3-safetensors-pip python3-av-pip" -->
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-safetensors-pip</exec_depend>
  <exec_depend>python3-av-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
