"""The evaluation table's conditions and numbers."""

import math

import pandas as pd
import pytest

from rtvla.analysis.rollout import RolloutError
from rtvla.analysis.speed_eval import CHAIN, metrics, parse_condition
from rtvla.models.tasks import get_task


def test_conditions_parse_into_speed_and_overrides(tmp_path):
    c = parse_condition("uniform:2")
    assert (c.name, c.speed, c.overrides, c.folder) == ("uniform:2", 2.0, {}, "uniform_2")
    c = parse_condition("schedule:4/2.5")
    assert c.speed == 2.5 and c.overrides == {"speed": {"transit_factor": 4.0}} and c.folder == "schedule_4_2.5"
    assert parse_condition("learned").overrides == {"speed": {"kind": "learned"}}
    model = tmp_path / "m.pt"
    model.write_bytes(b"x")
    assert parse_condition(f"learned:{model}").overrides["speed"]["model"] == str(model.resolve())
    for bad in ("uniform:fast", "schedule:4", "learned:/no/such.pt", "greedy:3"):
        with pytest.raises(RolloutError):
            parse_condition(bad)
    assert CHAIN["retimer"]["method"] == "accel_sqp" and CHAIN["command"]["kind"] == "mpc"


def test_throughput_counts_failed_episodes_and_resets():
    task = get_task("pick_and_latch")
    eps = pd.DataFrame({"success": [True, True, False, False], "cycle_time": [20.0, 30.0, math.nan, math.nan],
                        "failure_time": [math.nan, math.nan, 5.0, math.nan]})
    m = metrics(eps, "pick_and_latch", reset_time=10.0, durations=200.0)
    assert m["successes"] == 2 and m["success_rate"] == 0.5
    assert m["mean_cycle_time"] == 25.0
    assert m["speedup"] == pytest.approx(task.demo_time / 25.0)
    assert m["human_ratio"] == pytest.approx(25.0 / task.human_time)
    # 20 + 30 + 5 + 200 s of episodes, 4 resets of 10 s: 2 successes in 295 s.
    assert m["throughput"] == pytest.approx(3600 * 2 / 295.0)
