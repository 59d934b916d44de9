"""The `more-ros bench late` command: both rows, the same seeded stalls, one JSON object."""
import json

from more_ros import cli


def test_bench_late_prints_both_rows(capsys):
    rc = cli.main(["bench", "late", "--json", "--runs", "2", "--seconds", "0.4", "--kp", "30", "--kd", "1"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["held"] == {"late_torque_kp": 0.0, "late_torque_kd": 0.0, "falls": 0, "runs": 2}
    assert result["motor_pd"] == {"late_torque_kp": 30.0, "late_torque_kd": 1.0, "falls": 0, "runs": 2}
    assert "100 ms" in result["timing"]
