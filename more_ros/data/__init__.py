"""Recorded runs and datasets: rosbag2 (MCAP) recording, bag -> LeRobot-v3 conversion, the torch Dataset.

- schema: the recorded topics and message <-> numpy conversions (observation.state layout)
- bagwriter: crash-safe split MCAP writing (SplitBagWriter) and core-side recording (RunWriter)
- recorder: the recorder_node's core (throttling, monotonic stamps, periodic flush)
- episodes / lerobot / convert: ``more-ros bag2dataset``
- dataset: MoreDataset and ``more-ros dataset info``
- synthetic_bags: bags in the recorded schema without the simulator (benchmark, tests)

Collection (``more-ros collect``) is more_ros.collect; the episode loop is more_ros.episode.
"""
