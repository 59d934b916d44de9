"""sim_bridge: the MuJoCo Unitree Go2 simulation, its task scenes, and sim_node."""
