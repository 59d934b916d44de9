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

# Once spinning has stopped, tearing down (destroying the node, shutting rclpy down, the
# interpreter's exit) must end within this long; past it every thread's stack is printed to
# stderr and the process exits with status 1, instead of hanging until `up` kills it (its
# SIGINT grace period is 5 s).
TEARDOWN_DEADLINE_S = 3.0
# rclpy carries out a stop request (SIGINT, SIGTERM) by shutting its context down on a thread of
# its own, and for that moment callbacks and teardown can fail on handles being torn down (in a
# soak the gait controller, stopped by SIGINT, exited 1 on a pybind11 "Unable to convert call
# argument"). An error counts as the node's own only if the context is still up this long after it.
SHUTDOWN_RACE_S = 1.0


# The executor that spins a node process and an in-process graph (environment MORE_ROS_EXECUTOR):
# "events", rclpy's EventsExecutor (C++, rclpy.experimental in Jazzy), or "single", its
# SingleThreadedExecutor, which rebuilds its wait set of every entity in Python on each wake-up
# (the 500 Hz sim and gait controller wake 1,000-2,000 times a second; docs/experiments.md,
# "The executor of the node processes").
EXECUTORS = ("events", "single")
EXECUTOR_ENV = "MORE_ROS_EXECUTOR"
SPIN_PERIOD_S = 0.1  # the longest a node process goes without looking at its context


def executor_kind() -> str:
    import os  # here, not at the top: see the module's docstring

    kind = os.environ.get(EXECUTOR_ENV, "") or EXECUTORS[0]
    if kind not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV}={kind!r}: expected one of {', '.join(EXECUTORS)}")
    return kind


def make_executor(context=None):
    """A new executor of the kind ``executor_kind()`` names, on ``context`` (None: rclpy's default)."""
    if executor_kind() == "events":
        from rclpy.experimental import EventsExecutor  # here, not at the top: see the module's docstring
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor  # here, not at the top: as above
    return SingleThreadedExecutor(context=context)


def _stopping(rclpy) -> bool:
    """Whether the context is down, or goes down within SHUTDOWN_RACE_S."""
    import time  # here, not at the top: see the module's docstring

    deadline = time.monotonic() + SHUTDOWN_RACE_S
    while rclpy.ok() and time.monotonic() < deadline:
        time.sleep(0.02)
    return not rclpy.ok()


def spin(node_class, args=None) -> None:
    """Init rclpy, spin ``node_class()`` until Ctrl-C or shutdown, clean up within the deadline."""
    import faulthandler  # here, not at the top: see the module's docstring

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import uninstall_signal_handlers

    executor_kind()  # a bad MORE_ROS_EXECUTOR fails before rclpy starts
    rclpy.init(args=args)
    node = None
    try:
        node = node_class()
        executor = make_executor()
        executor.add_node(node)
        # spin_once in a loop, not spin(): the EventsExecutor's spin() keeps the GIL, so that
        # neither Python's signal handling nor another thread would run again
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if not _stopping(rclpy):  # a real error, not a callback racing the shutdown
            raise
    finally:
        faulthandler.dump_traceback_later(TEARDOWN_DEADLINE_S, exit=True)  # C thread: fires even if the GIL is held
        try:
            if node is not None:
                node.destroy_node()
        except Exception:
            if not _stopping(rclpy):  # as above: tearing down while the signal's shutdown runs is no error
                raise
        finally:
            rclpy.try_shutdown()
            # try_shutdown keeps rclpy's handlers, which swallow SIGINT / SIGTERM once the context is
            # down: from here a signal acts as it would in any program (a second Ctrl-C ends it)
            uninstall_signal_handlers()
