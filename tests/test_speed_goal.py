"""The learned-speed goal check on a synthetic evaluate table."""

import re

import pandas as pd
import pytest

from rtvla.analysis.speed_figures import speed_cycle_figure
from rtvla.analysis.speed_goal import goal_rows, parse_models
from rtvla.models.tasks import get_task


def _row(cond, rate, cycle, tp):
    return {"task": "pick_and_latch", "condition": cond, "success_rate": rate, "mean_cycle_time": cycle,
            "throughput": tp}


def test_the_best_throttle_row_is_judged_against_schedule_failure_rate_and_uniform():
    human = get_task("pick_and_latch").human_time
    table = pd.DataFrame([_row("uniform:1", 1.0, 49.0, 60.0), _row("schedule:4/2.5", 1.0, 17.5, 131.0),
                          _row("learned:pick_and_latch", 0.0, float("nan"), 0.0),
                          _row("learned:latch_day2", 1.0, 0.8 * human, 150.0),
                          _row("learned:latch_day3", 0.95, 0.85 * human, 146.0),
                          _row("learned:latch_day5_relabelled", 1.0, 0.9 * human, 140.0)])
    rows = goal_rows(table).set_index("goal")
    assert set(rows["model"]) == {"learned:latch_day2"}  # the highest throughput of the day models
    assert rows["met"].tolist() == [True, True, True]
    assert abs(rows["bound"].iloc[1] - 1.1 * 131.0) < 1e-9  # a day model's variant is not the failure-rate model
    slower = table.assign(throughput=table["throughput"].where(table["condition"] != "learned:latch_day2", 140.0))
    slower = slower[~slower["condition"].isin(["learned:latch_day3", "learned:latch_day5_relabelled"])]
    judged = goal_rows(slower).set_index("goal")
    assert judged["met"].tolist() == [True, False, True]
    assert goal_rows(table[table["condition"] != "schedule:4/2.5"])["goal"].tolist() == ["missing rows"]


def test_a_model_chosen_beforehand_is_judged_instead_of_the_best_on_the_table():
    human = get_task("pick_and_latch").human_time
    table = pd.DataFrame([_row("uniform:1", 1.0, 49.0, 60.0), _row("schedule:4/2.5", 1.0, 17.5, 131.0),
                          _row("learned:latch_day2", 1.0, 0.8 * human, 150.0),
                          _row("learned:latch_day3", 0.95, 0.95 * human, 120.0)])
    rows = goal_rows(table, {"pick_and_latch": "learned:latch_day3"}).set_index("goal")
    assert set(rows["model"]) == {"learned:latch_day3"}
    assert rows["met"].tolist() == [False, False, False]
    assert abs(rows["bound"].iloc[1] - 1.1 * 131.0) < 1e-9  # the other day model is not a failure-rate model
    with pytest.raises(ValueError, match="latch_day9"):
        goal_rows(table, {"pick_and_latch": "learned:latch_day9"})
    with pytest.raises(ValueError, match="shirt_folding"):
        goal_rows(table, {"shirt_folding": "learned:shirt_day1"})


def test_model_arguments_are_parsed_and_a_malformed_one_is_named():
    assert parse_models(["pick_and_latch=learned:latch3_day7", "shirt_folding=learned:a=b"]) == {
        "pick_and_latch": "learned:latch3_day7", "shirt_folding": "learned:a=b"}
    for bad in ("pick_and_latch", "=learned:x", "pick_and_latch="):
        with pytest.raises(ValueError, match=re.escape(repr(bad))):
            parse_models([bad])
    with pytest.raises(ValueError, match="already has --model pick_and_latch=learned:a"):
        parse_models(["pick_and_latch=learned:a", "pick_and_latch=learned:b"])


def test_the_cycle_figure_draws_the_chosen_model_and_refuses_a_missing_one(tmp_path):
    table = pd.DataFrame([_row("uniform:1", 1.0, 49.0, 60.0), _row("schedule:4/2.5", 1.0, 17.5, 131.0),
                          _row("learned:latch_day2", 1.0, 18.0, 150.0)])
    assert speed_cycle_figure(table, tmp_path / "c.png", {"pick_and_latch": "learned:latch_day2"}).is_file()
    with pytest.raises(ValueError, match="latch_day9"):
        speed_cycle_figure(table, tmp_path / "d.png", {"pick_and_latch": "learned:latch_day9"})
    with pytest.raises(ValueError, match="shirt_folding"):
        speed_cycle_figure(table, tmp_path / "e.png", {"shirt_folding": "learned:shirt_day1"})
