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


def _fake_collection(folder, task="pick_and_latch"):
    """A collection sweep's chunk files, synthetic: failures at 3x/4x near s = 7."""
    import numpy as np

    from rtvla.analysis.speed_dataset import CHUNK_COLUMNS, FEATURE_COLUMNS
    from rtvla.models.speed.features import FEATURE_VERSION

    rng = np.random.default_rng(0)
    rows = []
    for seed in range(10000, 10008):
        for speed in (1.0, 2.0, 3.0, 4.0):
            fail = speed >= 3
            for k, s in enumerate(np.arange(0.0, 7.0 if fail else 20.0, 0.3)):
                rows.append([task, seed, speed, k + 1, 0.1 * k, 0.1 * k + 0.07, 0.1 * k + 0.05, s, speed,
                             FEATURE_VERSION, "failure" if fail else "success", not fail, 2.0 if fail else np.nan,
                             7.0 if fail else np.nan, 49.28] + list(rng.normal(size=len(FEATURE_COLUMNS)) + s / 5))
    t = pd.DataFrame(rows, columns=list(CHUNK_COLUMNS) + list(FEATURE_COLUMNS))
    (folder / "chunks").mkdir(parents=True)
    t.to_parquet(folder / "chunks" / "a.parquet", index=False)


def test_train_speed_writes_a_model_file_with_its_command_and_check(tmp_path, capsys):
    from rtvla.cli import main
    from rtvla.models.speed.load import load_speed_model

    _fake_collection(tmp_path / "collect")
    out = tmp_path / "m.pt"
    assert main(["train-speed", "--task", "latch", "--data", str(tmp_path / "collect"), "--epochs", "30",
                 "--ignore", "s_start", "--out", str(out), "--quiet"]) == 0
    m = load_speed_model(out)
    assert m.kind == "failure_rate" and m.training["task"] == "pick_and_latch"
    assert m.training["seeds"] == list(range(10000, 10008)) and list(m.training["config"]["ignore"]) == ["s_start"]
    assert "held-out seeds" in capsys.readouterr().out
    assert m.training["failed_chunks"] > 0
    assert main(["train-speed", "--task", "latch", "--data", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "no chunk files" in capsys.readouterr().err
