"""The ``main()`` every node executable shares (a leaf module: sim_bridge's node uses it too)."""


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
        node.destroy_node()
        rclpy.try_shutdown()
