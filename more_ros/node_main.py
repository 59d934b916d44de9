"""The node executables: their entry points and the ``main()`` they share.

A leaf module (sim_bridge's node uses it too) that imports nothing at the top, so that setup.py
can read ``NODES`` from it before the package is installed.
"""

# executable -> entry point (setup.py's console scripts; `more-ros up` runs them from a source tree)
NODES = {
    "sim_node": "sim_bridge.sim_node:main",
    "gait_controller_node": "more_ros.nodes.gait_controller_node:main",
    "vla_node": "more_ros.nodes.vla_node:main",
    "expert_node": "more_ros.nodes.expert_node:main",
    "recorder_node": "more_ros.nodes.recorder_node:main",
}


def spin(node_class, args=None) -> None:
    """Init rclpy, spin ``node_class()`` until Ctrl-C or shutdown, clean up."""
    import rclpy  # here, not at the top: importing this module must not need rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = node_class()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():  # a real error, not a publish racing the shutdown
            raise
    finally:
        try:
            node.destroy_node()
        except Exception:
            if rclpy.ok():  # as above: tearing down while the signal's shutdown runs is no error
                raise
        rclpy.try_shutdown()
