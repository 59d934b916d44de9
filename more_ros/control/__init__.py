"""The gait controller: 12-D MoRE command -> Go2 joint torques (no rclpy here).

Split as in unitree_guide: :mod:`.gait_scheduler` (phase clock, contact
schedule), :mod:`.swing` (swing trajectory), :mod:`.foot_placement` (Raibert
touchdown, planted-foot motion), :mod:`.kinematics` (analytic leg IK / FK /
Jacobian), :mod:`.controller` (GaitController: all of it plus joint PD and
feed-forward). :mod:`.closed_loop` runs it on Go2Sim without ROS (tests, the gait
benchmark ``more_ros.bench.gait``).
"""
