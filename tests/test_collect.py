"""rtvla collect: the failure window, the seeds, and a short collection that resumes."""

import json

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.collect import (COLLECTION_SEED_BASE, DAY_COLUMNS, CollectConfig, collection_seed,
                                    episode_spec, failure_window_mask)
from rtvla.analysis.rollout import RolloutError, build_scenario
from rtvla.analysis.speed_dataset import FEATURE_COLUMNS
from rtvla.cli import main
from rtvla.models.operator import OperatorMemory
from rtvla.models.speed.labels import lookahead_min
from rtvla.models.speed.load import load_speed_model


def test_the_labels_near_a_failure_are_dropped():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 9.0])
    drop = failure_window_mask(t, [3.0], before=1.5, after=0.5)
    assert drop.tolist() == [False, False, False, True, True, True, True, True, False, False]
    two = failure_window_mask(t, [1.0, 9.0], before=0.5, after=0.0)
    assert two.tolist() == [False, True, True, False, False, False, False, False, False, True]
    assert not failure_window_mask(t, [], 1.5, 0.5).any()
    assert not failure_window_mask(t, [np.nan], 1.5, 0.5).any()  # no failure time: nothing near it
    with pytest.raises(ValueError, match="before and after"):
        failure_window_mask(t, [3.0], before=-1.0, after=0.5)


def test_collection_seeds_never_meet_the_evaluation_seeds():
    seeds = {collection_seed(d, e) for d in range(50) for e in range(1000)}
    assert len(seeds) == 50 * 1000 and min(seeds) == COLLECTION_SEED_BASE
    assert not seeds & set(range(100))
    with pytest.raises(RolloutError, match="episode in 0..999"):
        collection_seed(0, 1000)


def test_a_collection_episode_runs_the_full_chain_with_the_operator():
    cfg = CollectConfig("latch", days=2, episodes=3)
    memory = OperatorMemory(lever=tuple(np.linspace(-1, 1, 21)))
    s = build_scenario(episode_spec(cfg, 1, 2, memory, "model.pt"))
    assert s.seed == COLLECTION_SEED_BASE + 1002 and s.plant.kind == "lag"
    assert s.retimer.method == "accel_sqp" and s.command.kind == "mpc" and s.policy.compensate_delays
    assert s.task.interventions and s.throttle.kind == "operator" and s.throttle.lever == list(memory.lever)
    assert s.speed.kind == "learned" and s.speed.model == "model.pt" and s.speed.cap == 4.0 and s.speed.factor == 1
    day0 = build_scenario(episode_spec(cfg, 0, 0, OperatorMemory.fresh(21), None))
    assert day0.speed.kind == "constant" and day0.speed.factor == cfg.base_speed
    with pytest.raises(RolloutError, match="bound"):
        CollectConfig("latch", days=1, episodes=1, bound=1.0)
    with pytest.raises(Exception, match="unknown key"):
        CollectConfig("latch", days=1, episodes=1, overrides="{speed: {fast: 2}}")


def test_a_short_collection_trains_each_day_deploys_it_and_resumes(tmp_path):
    out = tmp_path / "c"
    # Short episodes (3 s of the task) keep the test small; everything else is a real collection.
    args = ["collect", "--task", "latch", "--episodes", "1", "--epochs", "30", "--set", "{duration: 3.0}",
            "--quiet", "--out", str(out)]
    assert main(args + ["--days", "1"]) == 0
    first = (out / "day0" / "episodes" / "000.json").read_text()
    labels = pd.read_parquet(out / "day0" / "labels.parquet")
    assert {"factor", "factor_run", "base", "throttle", "dropped", "phase", "day", "episode"} <= set(labels.columns)
    assert set(FEATURE_COLUMNS) <= set(labels.columns) and len(labels) >= 3
    assert np.allclose(labels["base"], 1.0) and np.allclose(labels["factor_run"], labels["throttle"])
    # The label: the slowest factor within the default look-ahead after each chunk.
    np.testing.assert_allclose(labels["factor"], lookahead_min(labels["t_request"], labels["factor_run"], 0.15))
    # The episode ended unfinished at 3 s: its last 1.5 s of labels are dropped.
    assert labels["dropped"].tolist() == (labels["t_answer"] >= 1.5).tolist()
    # One more day on the same folder: day 0 is not run again; day 1 runs on day 0's model.
    assert main(args + ["--days", "2"]) == 0
    assert (out / "day0" / "episodes" / "000.json").read_text() == first
    day1 = json.loads((out / "day1" / "episodes" / "000.json").read_text())
    assert day1["row"]["seed"] == COLLECTION_SEED_BASE + 1000
    assert day1["memory_before"] == json.loads(first)["memory_after"]  # the person remembers yesterday
    labels1 = pd.read_parquet(out / "day1" / "labels.parquet")
    model0 = load_speed_model(out / "models" / "day0.pt")
    np.testing.assert_allclose(labels1["base"], np.minimum(model0.predict(labels1[list(FEATURE_COLUMNS)]), 4.0))
    model1 = load_speed_model(out / "models" / "day1.pt")
    assert model1.training["days"] == [0, 1]
    kept = int((~labels["dropped"]).sum() + (~labels1["dropped"]).sum())
    assert model1.training["rows"] == kept
    curve = pd.read_csv(out / "days.csv")
    assert list(curve.columns) == list(DAY_COLUMNS) and curve["day"].tolist() == [0, 1]
    # Another configuration on the same folder is refused.
    assert main(["collect", "--task", "latch", "--episodes", "2", "--days", "1", "--quiet", "--out", str(out)]) == 2


def test_a_folder_from_before_the_label_look_ahead_resumes_only_as_it_was_made(tmp_path):
    from rtvla.analysis.collect import CONFIG_VERSION, Collection
    import dataclasses
    old = dataclasses.asdict(CollectConfig("latch", days=2, episodes=1))
    old.pop("label_window")  # written before the field existed: its labels were the factors as run
    (tmp_path / "collect.json").write_text(json.dumps({"config_version": CONFIG_VERSION, **old}))
    assert Collection.read(tmp_path).cfg.label_window == 0.0
    Collection(CollectConfig("latch", days=3, episodes=1, label_window=0.0), tmp_path, progress=False)
    with pytest.raises(RolloutError, match="label_window"):
        Collection(CollectConfig("latch", days=3, episodes=1), tmp_path, progress=False)


def test_train_days_must_be_a_count_of_days():
    assert CollectConfig("latch", days=2, episodes=1, train_days=3).train_days == 3
    for bad in (-1, 1.5, True):
        with pytest.raises(RolloutError, match="train_days"):
            CollectConfig("latch", days=2, episodes=1, train_days=bad)
