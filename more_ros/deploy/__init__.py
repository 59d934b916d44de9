"""Deployment without the ROS 2 CLI: ``more-ros up`` (the node graph) and ``more-ros instruct``."""
