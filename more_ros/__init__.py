"""more_ros: MoRE on a simulated Unitree Go2 under ROS 2 Jazzy."""
__version__ = "0.1.0"
