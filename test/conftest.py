"""Shared test set-up: headless MuJoCo, an isolated DDS domain, and rclpy contexts."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# Each pytest process gets its own DDS domain, so parallel runs on one machine never
# hear each other's /joint_torques.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# Loopback UDP only: twice a full run hung at its last tests with Fast DDS's shared-memory transport
# busy in its own threads (participant creation; eProsima/Fast-DDS#3490 describes the like).
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")

import pytest  # noqa: E402


def pytest_collection_modifyitems(items):
    """Every test that takes an rclpy context talks over DDS: mark it ``ros``."""
    for item in items:
        if "ros_context" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ros)


@pytest.fixture(scope="session", autouse=True)
def onnx_graph_of_the_shipped_policy():
    """vla_node and bench vla run the ONNX engine, which exports a checkpoint's graphs on their first
    use (about 15 s, then cached): done here once, so that no node's start in a test waits on it."""
    from more_ros.model.policy import DEFAULT_CHECKPOINT, MorePolicy

    if DEFAULT_CHECKPOINT.is_file():
        MorePolicy.from_checkpoint(DEFAULT_CHECKPOINT, engine="onnx")


@pytest.fixture
def one_torch_thread():
    """torch on one thread for the test, restored after it: a toy model's steps run faster so."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def ros_context():
    """A fresh rclpy context, shut down after the test."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    context.try_shutdown()


def pytest_addoption(parser):
    group = parser.getgroup("fuzz", "test/test_faults.py: malformed messages on every node topic")
    group.addoption("--fuzz-messages", type=int, default=300,
                    help="messages sent to each node (default 300; the long run: 10000)")
    group.addoption("--fuzz-seed", type=int, default=0, help="seed of the fuzz messages (default 0)")
