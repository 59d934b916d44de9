"""The node executables' shared main: a stop request always ends the process, a hung teardown too."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from more_ros.node_main import TEARDOWN_DEADLINE_S

pytestmark = pytest.mark.ros

# A node that says when it spins, whose destroy_node sleeps for ``HANG_S`` (0: no hang) and whose
# timer raises on its fifth call when ``FAIL`` is set.
NODE = textwrap.dedent("""
    import os, sys, time
    from rclpy.node import Node
    from more_ros.node_main import spin

    class Sleepy(Node):
        def __init__(self):
            super().__init__("sleepy")
            self.calls = 0
            self.create_timer(0.05, self.tick)

        def tick(self):
            self.calls += 1
            print("spinning", flush=True)
            if os.environ.get("FAIL") and self.calls == 5:
                raise RuntimeError("the node's own error")

        def destroy_node(self):
            time.sleep(float(os.environ["HANG_S"]))
            return super().destroy_node()

    spin(Sleepy)
""")


def run_and_interrupt(hang_s: float) -> tuple[int, float, str]:
    """Start the node, SIGINT it once it spins: (exit status, seconds to exit, stderr)."""
    env = dict(os.environ, HANG_S=str(hang_s), FAIL="", ROS_DOMAIN_ID=str(150 + os.getpid() % 50))
    proc = subprocess.Popen([sys.executable, "-c", NODE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == "spinning"
        proc.send_signal(signal.SIGINT)
        start = time.monotonic()
        code = proc.wait(timeout=TEARDOWN_DEADLINE_S + 10)
        return code, time.monotonic() - start, proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()


def test_sigint_stops_a_spinning_node_with_status_0():
    code, seconds, err = run_and_interrupt(0.0)
    assert code == 0, err
    assert seconds < TEARDOWN_DEADLINE_S


def test_a_teardown_that_hangs_ends_at_the_deadline_with_every_stack_printed():
    code, seconds, err = run_and_interrupt(60.0)
    assert code == 1
    assert TEARDOWN_DEADLINE_S - 0.5 < seconds < TEARDOWN_DEADLINE_S + 3.0
    assert "Timeout" in err and "destroy_node" in err, err  # faulthandler's dump names the hung frame


def test_a_callbacks_own_error_still_ends_the_node_with_status_1_and_its_traceback():
    env = dict(os.environ, HANG_S="0", FAIL="1", ROS_DOMAIN_ID=str(150 + os.getpid() % 50))
    proc = subprocess.run([sys.executable, "-c", NODE], capture_output=True, text=True, env=env, timeout=30)
    assert proc.returncode == 1 and "RuntimeError: the node's own error" in proc.stderr, proc.stderr
