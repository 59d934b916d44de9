# Gait controller (more_ros.control.controller.GaitParams) and gait_controller_node.
# ROS 2 parameter-file format: --ros-args --params-file config/gait.yaml.
# The defaults in GaitParams and in the node match this file (test_gait_node checks).
gait_controller_node:
  ros__parameters:
    # joint PD, [hip, thigh, calf]
    kp_stance: [60.0, 60.0, 60.0]        # N m / rad
    kd_stance: [2.0, 2.0, 2.0]           # N m s / rad
    kp_swing: [40.0, 40.0, 40.0]
    kd_swing: [1.5, 1.5, 1.5]
    damping_kd: 3.0                      # legs in damping (no fresh joint state)
    # gait
    duty: 0.55                           # stance fraction of a foot's cycle (walk-these-ways: 0.5; 0.55 fell less)
    gravity_feedforward: 1.0             # fraction of m g carried by the stance-leg J^T F feed-forward
    raibert_gain_s: 0.1                  # touchdown += k (v_measured - v_commanded)
    velocity_filter_tau_s: 0.05
    velocity_integrator_gain: 3.0        # 1/s
    velocity_integrator_limit_mps: 0.5
    yaw_integrator_gain: 3.0
    yaw_integrator_limit_radps: 0.4
    max_foot_offset_m: [0.13, 0.05]      # |x|, |y| of a foot target from its nominal point (workspace)
    # stride governor: the commanded twist (vx, vy, wz), and the stepping twist incl. the velocity
    # integrator, are scaled by one factor until each foot's half-stride (v + wz x p) duty / (2 f)
    # fits in max_foot_offset_m - stride_margin_m; while it cuts, the integrator holds (anti-windup).
    # Tracking is still reported against the command as sent.
    stride_margin_m: [0.0, 0.015]
    max_swing_s: 0.15                    # low f: duty rises to 1 - f max_swing_s (0.5/s), swing at most this long
    foot_x_offset_m: 0.0
    min_hip_height_m: 0.12               # pitch limited so that no hip comes lower (crawl height + big phi)
    min_leg_length_m: 0.12               # swing apex limited so that no swing foot comes closer to its hip (0.10 fell more)
    swing_measured_attitude: true
    # command ramps
    accel_limit_mps2: 2.0
    yaw_accel_limit_radps2: 4.0
    height_rate_mps: 0.3
    pitch_rate_radps: 1.0
    width_rate_mps: 0.3
    phase_rate_cps: 0.5                  # theta1..3 blend through the phase clock (0.5 fell less than 1.0)
    stand_ramp_s: 0.6
    stop_speed_mps: 0.05
    # node
    command_timeout_s: 0.5               # older command -> ramp to zero velocity and stand
    joint_state_timeout_s: 0.1           # no joint state for this long -> legs in damping
