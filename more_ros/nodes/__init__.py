"""The thin rclpy nodes of more_ros (sim_node lives in sim_bridge) and the in-process graph harness."""
