"""An episode with interventions: failures are counted, the episode goes on, the row says it all."""

import math

import pytest

from rtvla.analysis.rollout import EpisodeSpec, episode_row, intervention_list
from rtvla.analysis.rollout import build_scenario
from rtvla.diagrams.closed_loop import run
from rtvla.models.tasks import get_task


def _episode(interventions: bool):
    spec = EpisodeSpec("latch", 3.0, seed=1, plant="lag",
                       overrides="{duration: 7.0, task: {interventions: %s}}" % str(interventions).lower())
    result = run(build_scenario(spec))
    return result, episode_row(spec, result.summary, result.log)


def test_at_3x_latch_the_placements_are_interventions_and_the_episode_goes_on():
    result, row = _episode(True)
    s = result.summary
    assert s["n_interventions"] >= 2 and row["n_interventions"] == s["n_interventions"]
    phases = intervention_list(row, "intervention_phases")
    names = [p.name for p in get_task("pick_and_latch").phases]
    index = [names.index(p) for p in phases]
    # One per phase at most, in task order: the episode reached later phases after the first failure.
    assert index == sorted(set(index)) and all(get_task("pick_and_latch").phases[i].precise for i in index)
    times = intervention_list(row, "intervention_times")
    assert times == sorted(times) and times[-1] < 7.0
    assert row["failure_phase"] == phases[0] and row["failure_time"] == pytest.approx(times[0], abs=1e-3)
    assert not row["success"] and row["outcome"] == "failure" and not row["completed"]  # 7 s: not finished
    assert math.isnan(row["episode_time"]) and row["intervention_cost"] == 10.0 * s["n_interventions"]
    # Without interventions the same episode stops at the first placement.
    stopped, row0 = _episode(False)
    assert row0["n_interventions"] == 0 and row0["failure_phase"] == phases[0]
    assert row0["failure_time"] == pytest.approx(times[0], abs=1e-3)
    assert stopped.log["time"].iloc[-1] < result.log["time"].iloc[-1]
