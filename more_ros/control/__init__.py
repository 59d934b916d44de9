"""The gait controller: 12-D MoRE command -> Go2 joint torques (no rclpy here).

Split as in unitree_guide: :mod:`.gait_scheduler` (phase clock, contact
schedule), :mod:`.swing` (swing trajectory), :mod:`.foot_placement` (Raibert
touchdown, planted-foot motion), :mod:`.kinematics` (analytic leg IK / FK /
Jacobian), :mod:`.controller` (GaitController: all of it plus joint PD and
feed-forward). :mod:`.rollout` runs it closed-loop on Go2Sim; :mod:`.bench`
is ``more-ros bench gait``.
"""
