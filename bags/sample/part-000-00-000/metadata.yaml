rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    more_ros.policies: '{"crawl:0": {"policy": "expert", "quality": "expert"}, "crawl:1":
      {"policy": "expert", "quality": "expert"}, "distinguish:0": {"policy": "expert",
      "quality": "expert"}, "distinguish:1": {"policy": "expert", "quality": "expert"},
      "go_avoid:0": {"policy": "wrong_target", "quality": "suboptimal"}, "go_avoid:1":
      {"policy": "wander", "quality": "suboptimal"}, "go_through:0": {"policy": "delayed",
      "quality": "suboptimal"}, "go_through:1": {"policy": "expert", "quality": "expert"},
      "go_to:0": {"policy": "expert", "quality": "expert"}, "go_to:1": {"policy":
      "delayed", "quality": "suboptimal"}, "unload:0": {"policy": "wrong_target",
      "quality": "suboptimal"}, "unload:1": {"policy": "delayed", "quality": "suboptimal"}}'
  duration:
    nanoseconds: 107180000000
  files:
  - duration:
      nanoseconds: 4402000000
    message_count: 495
    path: part-000-00-000_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  - duration:
      nanoseconds: 2926000000
    message_count: 331
    path: part-000-00-000_1.mcap
    starting_time:
      nanoseconds_since_epoch: 5402000000
  - duration:
      nanoseconds: 10602000000
    message_count: 1177
    path: part-000-00-000_2.mcap
    starting_time:
      nanoseconds_since_epoch: 9328000000
  - duration:
      nanoseconds: 7602000000
    message_count: 847
    path: part-000-00-000_3.mcap
    starting_time:
      nanoseconds_since_epoch: 20930000000
  - duration:
      nanoseconds: 4002000000
    message_count: 451
    path: part-000-00-000_4.mcap
    starting_time:
      nanoseconds_since_epoch: 29532000000
  - duration:
      nanoseconds: 6434000000
    message_count: 717
    path: part-000-00-000_5.mcap
    starting_time:
      nanoseconds_since_epoch: 34534000000
  - duration:
      nanoseconds: 7802000000
    message_count: 869
    path: part-000-00-000_6.mcap
    starting_time:
      nanoseconds_since_epoch: 41968000000
  - duration:
      nanoseconds: 20002000000
    message_count: 2211
    path: part-000-00-000_7.mcap
    starting_time:
      nanoseconds_since_epoch: 50770000000
  - duration:
      nanoseconds: 6602000000
    message_count: 737
    path: part-000-00-000_8.mcap
    starting_time:
      nanoseconds_since_epoch: 71772000000
  - duration:
      nanoseconds: 11402000000
    message_count: 1265
    path: part-000-00-000_9.mcap
    starting_time:
      nanoseconds_since_epoch: 79374000000
  - duration:
      nanoseconds: 6602000000
    message_count: 737
    path: part-000-00-000_10.mcap
    starting_time:
      nanoseconds_since_epoch: 91776000000
  - duration:
      nanoseconds: 7802000000
    message_count: 869
    path: part-000-00-000_11.mcap
    starting_time:
      nanoseconds_since_epoch: 99378000000
  message_count: 10706
  relative_file_paths:
  - part-000-00-000_0.mcap
  - part-000-00-000_1.mcap
  - part-000-00-000_2.mcap
  - part-000-00-000_3.mcap
  - part-000-00-000_4.mcap
  - part-000-00-000_5.mcap
  - part-000-00-000_6.mcap
  - part-000-00-000_7.mcap
  - part-000-00-000_8.mcap
  - part-000-00-000_9.mcap
  - part-000-00-000_10.mcap
  - part-000-00-000_11.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 504
    topic_metadata:
      name: /camera/image_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 12
    topic_metadata:
      name: /instruction
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 504
    topic_metadata:
      name: /more/command
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32MultiArray
      type_description_hash: 
        RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
  - message_count: 4831
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 4831
    topic_metadata:
      name: /odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 24
    topic_metadata:
      name: /task/status
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
