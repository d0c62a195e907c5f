"""The whole closed loop, end to end, on both plants."""

import json

import numpy as np
import pandas as pd
import pytest

from rtvla.diagrams.closed_loop import build, run
from rtvla.diagrams.logs import save_episode
from rtvla.diagrams.scenario import load_scenario
from rtvla.systems.server.async_policy import AsyncPolicy
from rtvla.systems.client.chunk_executor import ChunkExecutor

TAU = 0.15


@pytest.fixture(scope="module", params=["lag", "arm"])
def episode(request):
    return run(load_scenario("default", f"{{plant: {{kind: {request.param}}}, duration: 10.0}}"))


def expected_columns(n=6):
    def idx(p):
        return [f"{p}[{i}]" for i in range(n)]
    return (["time", "episode"] + idx("plant.q") + idx("plant.v") + idx("command.y") + idx("executor.reference")
            + [f"executor.{f}" for f in ChunkExecutor.STATUS_FIELDS]
            + [f"executor.request.{f}" for f in ("request_id", "t_request", "t_start", "s_start")]
            + idx("executor.request.q_start") + ["proprio.stamp"] + idx("proprio.q")
            + [f"policy.{f}" for f in AsyncPolicy.STATUS_FIELDS]
            + ["camera.index", "camera.t_exposure", "camera.stamp", "camera.t_available"] + idx("camera.content"))


def test_the_log_has_every_column_and_one_row_per_tick(episode):
    log = episode.log
    assert sorted(log.columns) == sorted(expected_columns())
    assert len(log) == 2501
    np.testing.assert_allclose(np.diff(log["time"]), 0.004, atol=1e-12)
    # Only the camera's columns are empty, and only before its first exposure.
    nan = log.isna()
    assert not nan.drop(columns=[c for c in log.columns if c.startswith("camera.")]).any().any()
    assert (log.loc[nan.any(axis=1), "camera.index"] == -1).all()


def test_chunks_flow_and_splice_without_jumps(episode):
    s = episode.summary
    assert s["n_chunks"] >= 8 and s["n_rejected_chunks"] == 0
    assert s["n_inferences"] >= s["n_chunks"]
    first = episode.chunks.drop_duplicates("chunk_id")
    # The scripted policy continues the plan from the prefix end: no jump at a splice.
    assert first["jump"].max() < 1e-9
    assert (first["late"] == 0).all()
    # Latencies: the configured 50 +- 10 ms, plus one servo tick each way, quantised to ticks.
    lat = first["t_answer"] - first["t_request"]
    assert lat.min() >= 0.04 and lat.max() <= 0.06 + 2 * 0.004 + 1e-9


def test_the_realised_path_lags_the_reference_by_about_tau_on_ramps(episode):
    log = episode.log
    t = log["time"].to_numpy()
    r = log[[f"executor.reference[{i}]" for i in range(6)]].to_numpy()
    q = log[[f"plant.q[{i}]" for i in range(6)]].to_numpy()
    v = np.gradient(r, t, axis=0)
    lags = []
    for j in range(6):
        # Ticks well inside a ramp: the reference velocity has been constant (and
        # large enough to measure) for the last 4 tau.
        k = int(4 * TAU / 0.004)
        for i in range(k, len(t)):
            seg = v[i - k:i + 1, j]
            if abs(seg[-1]) > 0.1 and np.ptp(seg) < 1e-6:
                lags.append((r[i, j] - q[i, j]) / v[i, j])
    lags = np.array(lags)
    assert len(lags) > 100
    assert np.median(lags) == pytest.approx(TAU, rel=0.1)
    assert episode.summary["lag"] == pytest.approx(TAU, rel=0.1)


def test_proprio_reading_is_the_true_q_delayed(episode):
    log = episode.log
    if episode.scenario.plant.kind != "lag":
        pytest.skip("the log is at the servo period; ArmPlant's 1 ms samples are checked in test_proprio_sensor")
    t = log["time"].to_numpy()
    stamp = log["proprio.stamp"].to_numpy()
    i = np.flatnonzero(stamp > 0.1)
    # LagPlant: dt = h, so the reading stamped s holds q at the tick ceil((s - t_proprio)/h) h.
    src = np.rint(np.ceil((stamp[i] - 0.05) / 0.004 - 1e-9)).astype(int)
    q = log[[f"plant.q[{j}]" for j in range(6)]].to_numpy()
    rq = log[[f"proprio.q[{j}]" for j in range(6)]].to_numpy()
    np.testing.assert_array_equal(rq[i], q[src])
    np.testing.assert_allclose(t[i] - stamp[i], 0.004, atol=1e-12)  # readings arrive one tick after their stamp


def test_summary_figures_are_consistent_with_the_log(episode):
    s, log = episode.summary, episode.log
    err = log[[f"executor.reference[{i}]" for i in range(6)]].to_numpy() - log[
        [f"plant.q[{i}]" for i in range(6)]].to_numpy()
    assert s["tracking_rms"] == pytest.approx(np.sqrt(np.mean(err ** 2)))
    assert s["tracking_max"] == pytest.approx(np.abs(err).max())
    assert s["peak_velocity"] == pytest.approx(log[[f"plant.v[{i}]" for i in range(6)]].abs().to_numpy().max())
    assert 0 < s["peak_velocity"] < 3.14
    assert s["duration"] == pytest.approx(10.0)


def test_save_episode_writes_every_file(episode, tmp_path):
    paths = save_episode(episode, tmp_path / "out")
    for p in paths.values():
        assert p.is_file() and p.stat().st_size > 0
    pd.testing.assert_frame_equal(pd.read_parquet(paths["log"]), episode.log)
    assert len(pd.read_parquet(paths["chunks"])) == len(episode.chunks)
    assert json.loads(paths["summary"].read_text())["n_chunks"] == episode.summary["n_chunks"]
    assert load_scenario(str(paths["scenario"])) == episode.scenario


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = run(load_scenario("lag", "{duration: 3.0, seed: 5}"))
    b = run(load_scenario("lag", "{duration: 3.0, seed: 5}"))
    c = run(load_scenario("lag", "{duration: 3.0, seed: 6}"))
    pd.testing.assert_frame_equal(a.log, b.log)
    pd.testing.assert_frame_equal(a.chunks, b.chunks)
    assert not np.allclose(a.log["plant.q[0]"], c.log["plant.q[0]"])


def test_initial_pose_outside_the_limits_is_refused():
    with pytest.raises(ValueError, match="initial_q"):
        build(load_scenario("lag", "{initial_q: [9, 0, 0, 0, 0, 0]}"))


def test_the_mpc_command_stage_cuts_tracking_error_at_3x():
    base = run(load_scenario("fast3x", "{plant: {kind: lag}, duration: 6.0}"))
    mpc = run(load_scenario("mpc3x", "{plant: {kind: lag}, duration: 6.0}"))
    assert mpc.summary["tracking_rms"] <= 0.3 * base.summary["tracking_rms"]
    assert {"command.n_fallback", "command.q_estimate[0]"} <= set(mpc.log.columns)
    assert mpc.log["command.n_fallback"].iloc[-1] == 0
    # The command honours the joint velocity limit of the arm.
    y = mpc.log[[f"command.y[{i}]" for i in range(6)]].to_numpy()
    assert np.abs(np.diff(y, axis=0)).max() / 0.004 <= 6.28 + 1e-9


def test_a_task_episode_is_judged_by_the_monitor_and_ends_when_judged():
    s = load_scenario("lag", "{task: {name: pick_and_latch}, policy: {kind: surrogate}, duration: 80}")
    r = run(s)
    assert {"monitor.outcome", "monitor.failure_cause", "camera.content[6]"} <= set(r.log.columns)
    out = r.summary
    assert out["task"] == "pick_and_latch" and out["outcome"] in ("success", "failure")
    judged = r.log.index[r.log["monitor.outcome"] != 0][0]
    # The episode stops within one progress step (0.5 s) of the verdict.
    assert r.log["time"].iloc[-1] - r.log["time"].iloc[judged] <= 0.5 + 1e-9
    if out["outcome"] == "failure":
        assert out["failure_cause"] and out["failure_phase"]
    # The camera films the task's true objects (after the arm's joints).
    objs = np.concatenate([build(s).objects[o] for o in ("new_fixture", "top_half")])
    np.testing.assert_allclose(r.frames[[f"content[{i}]" for i in range(6, 12)]].iloc[-1], objs)


def test_a_task_needs_the_surrogate_policy():
    from rtvla.diagrams.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="scenario.policy.kind"):
        load_scenario("lag", "{task: {name: pick_and_latch}}")
    with pytest.raises(ScenarioError, match="scenario.task.name"):
        load_scenario("lag", "{task: {name: laundry}, policy: {kind: surrogate}}")


def test_delay_compensation_pairs_each_frame_with_the_reading_of_its_exposure():
    over = "{task: {name: pick_and_latch}, policy: {kind: surrogate, compensate_delays: %s}, duration: 6.0}"
    base = run(load_scenario("lag", over % "false"))
    comp = run(load_scenario("lag", over % "true"))
    b = base.chunks.drop_duplicates("chunk_id")
    c = comp.chunks.drop_duplicates("chunk_id")
    c = c[c["frame_index"] >= 0]
    # Compensated: the reading stamped exposure + t_proprio = stamp - t_camera + t_proprio.
    np.testing.assert_allclose(c["reading_stamp"] - c["frame_stamp"], 0.050 - 0.055, atol=1e-9)
    # Baseline: the newest reading, stamped well after the frame's stamp.
    b = b[b["frame_index"] >= 0]
    assert ((b["reading_stamp"] - b["frame_stamp"]) > 0.0).all()


def test_rtc_splices_without_a_jump_where_naive_asynchronous_execution_jumps():
    """Measured on the logged reference: the largest step at a splice against
    the largest step inside chunks (summary ``splice_jump_ratio``)."""
    over = "{duration: 4.0, seed: 3, executor: {mode: %s}}"
    rtc = run(load_scenario("lag", over % "rtc")).summary
    naive = run(load_scenario("lag", over % "naive")).summary
    sync = run(load_scenario("lag", over % "sync")).summary
    assert rtc["n_chunks"] >= 10 and naive["n_chunks"] >= 10 and sync["n_chunks"] >= 5
    assert rtc["splice_step_max"] <= rtc["chunk_step_max"] + 1e-12
    assert naive["splice_step_max"] > 3 * naive["chunk_step_max"]
    assert sync["splice_step_max"] <= sync["chunk_step_max"] + 1e-12  # it starts where it stopped


def test_a_policy_past_its_deadline_fails_the_task_with_policy_timeout():
    s = load_scenario("latch", "{plant: {kind: lag}, duration: 20, executor: {deadline: 0.3}, "
                               "policy: {latency: {kind: constant, mean: 0.5, spread: 0.0}}}")
    r = run(s)
    assert r.summary["outcome"] == "failure" and r.summary["failure_cause"] == "policy timeout"
    log = r.log
    t_timeout = float(log.loc[log["executor.policy_timeout"] > 0.5, "time"].iloc[0])
    assert r.summary["failure_time"] == pytest.approx(t_timeout, abs=0.0081)
    # The arm finished the plan it had and holds within the joint limits.
    from rtvla.models import arm
    lim = arm.joint_limits()
    ref = log[[f"executor.reference[{i}]" for i in range(6)]].to_numpy()
    assert np.all(ref >= lim.lower - 1e-12) and np.all(ref <= lim.upper + 1e-12)
    after = log["time"] >= t_timeout
    assert log.loc[after, "executor.request.request_id"].nunique() == 1  # no new request after it


def test_with_fitted_effects_the_reading_starts_as_the_sensor_reads_the_resting_arm():
    """No start-up transient: before t = 0 the sensor has already read the arm
    at rest through the effects (here a coarse encoder quantisation)."""
    s = load_scenario("lag", "{duration: 0.2, plant: {effects: [{name: quantisation, params: {delta: [0.07]}}]}}")
    r = run(s)
    loop = build(s)
    expected = loop.plant.reading_at_rest(loop.initial_q)
    assert np.any(np.abs(expected - loop.initial_q) > 1e-6)  # the quantisation does change the reading
    q_read = r.log[[f"proprio.q[{i}]" for i in range(6)]].to_numpy()
    np.testing.assert_allclose(q_read[:40], np.tile(expected, (40, 1)), atol=1e-12)
