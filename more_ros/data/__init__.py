"""Recorded runs and datasets: rosbag2 (MCAP) recording, bag -> LeRobot-v3 conversion, the torch Dataset.

- schema: the recorded topics and message <-> numpy conversions (observation.state layout)
- bagwriter: crash-safe split MCAP writing (SplitBagWriter) and core-side recording (RunWriter)
- recorder: the recorder_node's core (throttling, monotonic stamps, periodic flush)
- rollout / collect / collect_ros: ``more-ros collect`` (in-process and through the node graph)
- episodes / lerobot / convert: ``more-ros bag2dataset``
- dataset: MoreDataset and ``more-ros dataset info``
- bench: ``more-ros bench convert``; synthetic: bags without the simulator (bench, tests)
"""
