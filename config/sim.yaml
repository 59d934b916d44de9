# sim_node parameters (ros2 run more_ros sim_node --ros-args --params-file config/sim.yaml)
sim_node:
  ros__parameters:
    mode: lockstep            # lockstep (deterministic, waits for /joint_torques) | realtime
    realtime_factor: 1.0      # realtime mode: sim seconds per wall second
    image_rate_hz: 5.0
    image_width: 224
    image_height: 224
    odom_rate_hz: 50.0
    status_rate_hz: 1.0       # /task/status also goes out on every phase change
    publish_clock: true
    publish_instruction: true # the task's instruction on /instruction (latched) at each reset
    publish_privileged: true  # scene state as JSON on /sim/privileged with each frame (for a standalone expert_node)
    damping_kd: 2.0           # N m s/rad, joint damping until the first valid torques
    torque_timeout_s: 0.1     # sim s: older torques give way to the damping (a lost gait controller)
    # realtime mode: torques answering an earlier tick's state get a motor-side PD on the joint
    # motion since that state, tau + kp (q_k - q) + kd (dq_k - dq), as a motor driver's local loop
    # (the gait controller's stance gains; `more-ros bench late` measures the falls it saves)
    late_torque_kp: 60.0      # N m/rad (0 with late_torque_kd 0: held as they came)
    late_torque_kd: 2.0       # N m s/rad
    task: ""                  # "" = flat empty arena; else go_to | go_avoid | go_through | crawl | distinguish | unload
    seed: 0
    suite: ""                 # "" = config/suite_train.yaml; a path, or a file name in config/ (suite_heldout.yaml)
    base_frame: base
    odom_frame: odom
    camera_frame: front_camera
    # Topic names are parameters too (image_topic, camera_info_topic, joint_states_topic, imu_topic,
    # odom_topic, clock_topic, torques_topic, status_topic, reset_topic, instruction_topic); their
    # defaults come from more_ros.topics, so they are not repeated here.
