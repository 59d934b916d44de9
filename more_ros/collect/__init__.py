"""``more-ros collect``: scripted experts and sub-optimal policies on a suite, recorded as rosbag2.

- plan: which episode gets which task, seed, policy and bag
- in_process: the fast path (sim, gait controller and policy in one Python loop)
- through_ros: the real node graph records the episodes (lockstep)
- cli: the command line and its worker processes
"""
