# Data collection (more-ros collect) and the recorder / expert nodes.
# ROS 2 parameter-file format: the collect section gives `more-ros collect` its defaults
# (command-line options override them); the node sections serve
#   recorder_node --ros-args --params-file config/collect.yaml
#   expert_node   --ros-args --params-file config/collect.yaml
collect:
  ros__parameters:
    suite: config/suite_train.yaml
    suboptimal_fraction: 0.5      # QUARD-Auto-style share of sub-optimal episodes
    policies: [noisy, delayed, wrong_target, early_stop, wander]   # drawn uniformly
    image_size: 120               # camera px (the model's 120x120 input)
    workers: 1
    episodes_per_bag: 100         # a new bag after this many (bag2dataset holds one bag in memory)
    compression: zstd             # MCAP chunk compression: zstd | none
    finish_s: 3.0                 # after a success, record on until the expert stands (at most this long)

recorder_node:
  ros__parameters:
    bag_path: bags/recording      # a new rosbag2 directory (refuses to overwrite)
    # topics: default more_ros.topics.RECORDED_TOPICS (camera, instruction, command, joint states, odom, status)
    types: [""]                   # per topic; "" = the recorded schema's type (more_ros.topics.RECORDED_TOPICS)
    max_rates_hz: [-1.0]          # per topic (one value: all); 0 = keep all; < 0 = /joint_states and /odom at 50 Hz
    # best_effort_topics: default [the camera topic]: matched with any publisher; the others reliable
    flush_period_s: 2.0           # wall seconds between crash-safe splits
    queue_depth: 1000
    compress: true
    use_sim_time: true            # stamp with the simulator's /clock

expert_node:
  ros__parameters:
    policy: expert                # or noisy | delayed | wrong_target | early_stop | wander
    privileged_topic: /sim/privileged   # JSON of sim.privileged(), when not run in-process with the sim
    # image_topic / command_topic: default more_ros.topics (camera image, /more/command)
