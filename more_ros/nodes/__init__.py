"""The thin rclpy nodes of more_ros (sim_node lives in sim_bridge)."""


def spin(node_class, args=None) -> None:
    """What every node's ``main()`` does: init, spin until Ctrl-C or shutdown, clean up."""
    import rclpy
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
        node.destroy_node()
        rclpy.try_shutdown()
