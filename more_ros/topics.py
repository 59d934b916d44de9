"""Default topic names of the node graph (every node takes each as a parameter).

This module is their one home: nodes, the recorder, the bag converter and the
tests read the defaults from here.
"""
CAMERA_IMAGE = "/camera/image_raw"
CAMERA_INFO = "/camera/camera_info"
JOINT_STATES = "/joint_states"
IMU = "/imu"
ODOM = "/odom"
CLOCK = "/clock"
INSTRUCTION = "/instruction"
COMMAND = "/more/command"
CMD_VEL = "/cmd_vel"
# DAgger collection only: the command the learner executed, beside /more/command's expert label.
COMMAND_EXECUTED = "/more/command_executed"
COMMAND_AGE = "/more/command_age_ms"  # std_msgs/Float32 per command: its image's age when it went out
# std_msgs/Float32 per command: vla_node's own time on it, image arrival to publish (the age minus transport)
DECISION_TIME = "/more/decision_ms"
JOINT_TORQUES = "/joint_torques"
TASK_STATUS = "/task/status"
PRIVILEGED = "/sim/privileged"  # std_msgs/String JSON of the scene state scripted experts read (sim only)
RESET = "/sim/reset"  # std_srvs-free reset: std_msgs/String JSON {"task": ..., "seed": ...}

# What a recorded run holds, with each topic's message type (rosbag2 names).
RECORDED_TOPICS: dict[str, str] = {
    CAMERA_IMAGE: "sensor_msgs/msg/Image",
    INSTRUCTION: "std_msgs/msg/String",
    COMMAND: "std_msgs/msg/Float32MultiArray",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    ODOM: "nav_msgs/msg/Odometry",
    TASK_STATUS: "std_msgs/msg/String",
}
# Recorded where there is something to record (a reader takes the bag without them).
OPTIONAL_RECORDED_TOPICS: dict[str, str] = {
    COMMAND_EXECUTED: "std_msgs/msg/Float32MultiArray",
}
