"""analysis/bench_sim_parts: the figures it prints, and that it leaves the
systems it patches (the executor's tick, the policy's poll) as they were."""

import math

import pytest

from rtvla.analysis import bench_sim_parts
from rtvla.diagrams.scenario import ScenarioError
from rtvla.systems.server.async_policy import AsyncPolicy
from rtvla.systems.client.chunk_executor import ChunkExecutor

KEYS = ("floor_us", "python_event_us", "executor_tick_us", "policy_poll_us", "arm_plant_us", "arm_leaf_us",
        "lag_loop_us", "lag_loop_idle_us", "lag_loop_calls_us", "arm_loop_us", "arm_loop_idle_us",
        "arm_loop_calls_us", "chunk_us", "chunks_per_s")


def test_main_prints_every_figure_and_restores_the_patched_bodies(capsys):
    tick, poll = ChunkExecutor._tick, AsyncPolicy._poll
    result = bench_sim_parts.main(["--duration", "0.1", "--repeat", "1"])
    assert ChunkExecutor._tick is tick and AsyncPolicy._poll is poll
    for key in KEYS:
        assert math.isfinite(result[key]), key
    assert set(result["pybind_call_us"]) == {"get_mutable_value", "abstract get_value", "input Eval"}
    assert result["lag_loop_us"] > 0 and result["arm_loop_calls_us"] > 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("{")  # the JSON line ends the output


def test_patched_bodies_are_restored_when_the_run_fails():
    tick, poll = ChunkExecutor._tick, AsyncPolicy._poll
    with pytest.raises(ScenarioError):
        bench_sim_parts._loop_with_bodies_us("no_such_plant", bench_sim_parts._executor_calls,
                                             bench_sim_parts._policy_calls, 0.1, 1)
    assert ChunkExecutor._tick is tick and AsyncPolicy._poll is poll
