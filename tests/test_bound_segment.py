"""Segmenting runs into motion-bound / control-bound / slack; the Toppra motion bound; `rtvla bound`."""

import json

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.bound.motion import MotionLimits, motion_limits, toppra_duration
from rtvla.analysis.bound.report import bound_run
from rtvla.analysis.bound.segment import class_times, classify, phase_table, segment_run
from rtvla.cli import main
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.logs import save_episode
from rtvla.diagrams.scenario import dump_scenario, load_scenario

H = 0.004
LIMITS = MotionLimits(np.array([3.14] * 3 + [6.28] * 3), np.array([30.0] * 3 + [60.0] * 3),
                      np.array([600.0] * 3 + [1200.0] * 3))


def trapezoid(dist, joint, v, a, n=6):
    """A straight joint move of ``dist`` rad at velocity ``v`` and acceleration
    ``a`` (bang-coast-bang: the time-optimal move when v, a are the limits)."""
    ta = v / a
    if a * ta * ta > dist:
        ta = np.sqrt(dist / a)
        v = a * ta
    da = 0.5 * a * ta * ta
    tc = (dist - 2 * da) / v
    T = 2 * ta + tc
    t = np.arange(0.0, T + H / 2, H)
    x = np.where(t < ta, 0.5 * a * t ** 2,
                 np.where(t < ta + tc, da + v * (t - ta), dist - 0.5 * a * np.clip(T - t, 0, None) ** 2))
    q = np.zeros((t.size, n))
    q[:, joint] = x
    return t, q, T


@pytest.mark.parametrize("dist,joint", [(0.1, 0), (1.0, 1), (2.5, 4)])
def test_time_optimal_path_is_all_motion_bound_and_toppra_finds_its_duration(dist, joint):
    v, a = LIMITS.velocity[joint], LIMITS.acceleration[joint]
    t, q, T = trapezoid(dist, joint, v, a)
    res = classify(q, H, LIMITS, speed=np.ones(t.size), s_control=np.full(t.size, 10.0))
    assert np.all(res["cls"] == "motion")
    bound = toppra_duration(t, q, LIMITS)
    assert bound <= T  # never above what was achieved
    assert bound > 0.99 * T  # and the optimum is found


def min_jerk_move(dist, joint, T, n=6):
    t = np.arange(0.0, T + H / 2, H)
    x = np.clip(t / T, 0, 1)
    q = np.zeros((t.size, n))
    q[:, joint] = dist * x ** 3 * (10 - 15 * x + 6 * x * x)
    return t, q


@pytest.mark.parametrize("dist,joint", [(0.1, 0), (1.0, 2), (2.5, 5)])
def test_path_at_half_the_limits_with_ample_chunk_is_slack(dist, joint):
    # A smooth move timed so that its peak velocity (1.875 D/T), acceleration
    # (5.77 D/T^2) and jerk (60 D/T^3) are at most half the joint's limits.
    v, a, j = LIMITS.velocity[joint], LIMITS.acceleration[joint], LIMITS.jerk[joint]
    T = max(1.875 * dist / (0.5 * v), np.sqrt(5.7735 * dist / (0.5 * a)), np.cbrt(60 * dist / (0.5 * j)))
    t, q = min_jerk_move(dist, joint, T)
    res = classify(q, H, LIMITS, speed=np.ones(t.size), s_control=np.full(t.size, 5.0))
    assert np.all(res["cls"] == "slack")
    # (the 44 ms smoothing of the profiles flattens the jerk peaks of a short move)
    assert 0.25 < res["ratio"].max() < 0.55
    bound = toppra_duration(t, q, LIMITS)
    assert bound < 0.8 * T


def test_control_bound_and_waiting_and_retimer_bound_are_classified():
    t, q, _ = trapezoid(1.0, 0, 1.0, 5.0)
    n = t.size
    speed = np.full(n, 2.0)
    s_control = np.where(np.arange(n) < n // 2, 2.1, 5.0)  # first half: 2x is within 10 % of the control bound
    at_bound = np.zeros(n, bool)
    at_bound[-5:] = True
    waiting = np.zeros(n, bool)
    waiting[n // 2:n // 2 + 3] = True
    cls = classify(q, H, LIMITS, speed, s_control, at_bound, waiting)["cls"]
    assert np.all(cls[:n // 2] == "control")
    assert np.all(cls[n // 2:n // 2 + 3] == "control")
    assert np.all(cls[n // 2 + 3:-5] == "slack")
    assert np.all(cls[-5:] == "motion")
    times = class_times(cls, H)
    assert abs(sum(times.values()) - n * H) < 1e-12


def test_bad_path_is_an_error():
    with pytest.raises(ValueError, match="T >= 2"):
        toppra_duration(np.zeros(1), np.zeros((1, 6)), LIMITS)
    with pytest.raises(ValueError, match="velocity"):
        MotionLimits(np.array([0.0]), np.array([1.0]), np.array([1.0]))
    assert toppra_duration(np.arange(5) * H, np.zeros((5, 6)), LIMITS) == 0.0


@pytest.fixture(scope="module")
def latch_run():
    s = load_scenario("latch", "{duration: 7.0, plant: {kind: lag}, retimer: {method: accel_sqp}, "
                      "command: {kind: mpc}, speed: {factor: 2.0, transit_factor: 4.0}}")
    return s, run(s)


def test_run_toppra_bound_never_above_achieved_and_transit_at_4x_is_retimer_bound(latch_run):
    s, r = latch_run
    seg = segment_run(r.log, r.chunks, s)
    phases = phase_table(seg, s)
    assert len(phases) >= 3
    assert np.all(phases["motion_bound"] <= phases["achieved"])
    assert np.all(phases["motion_bound"] > 0)
    # 4x asks for steps below dt_min (25 ms / 4 < 8 ms): accel_sqp runs them at
    # dt_min, which is the retimer's lower bound: motion-bound.
    transit = phases[phases["kind"] == "transit"]
    assert np.all(transit["time_motion"] / transit["achieved"] > 0.5)
    assert np.all(transit["speed"].between(3.0, 3.2))
    precise = phases[phases["kind"] != "transit"]
    assert np.all(precise["time_slack"] > precise["time_motion"])
    cols = ["time_motion", "time_control", "time_slack"]
    assert np.allclose(phases[cols].sum(axis=1), phases["achieved"])


def test_uniform_1x_run_has_no_retimer_bound_and_is_mostly_slack():
    s = load_scenario("latch", "{duration: 3.0, plant: {kind: lag}}")
    r = run(s)
    seg = segment_run(r.log, r.chunks, s)
    assert not seg["step_at_bound"].any()
    assert (seg["cls"] == "slack").mean() > 0.9
    phases = phase_table(seg, s)
    assert np.all(phases["motion_bound"] <= phases["achieved"])


def test_cli_bound_on_a_simulate_folder_and_a_rollout_folder(tmp_path, latch_run, capsys):
    s, r = latch_run
    save_episode(r, tmp_path / "run")
    assert main(["bound", str(tmp_path / "run"), "--out", str(tmp_path / "out")]) == 0
    for name in ("bound_timeline.png", "bound_profile.png", "bound_phases.csv", "bound_summary.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    summary = json.loads((tmp_path / "out" / "bound_summary.json").read_text())
    assert abs(sum(summary["share"].values()) - 1.0) < 1e-9
    assert summary["bound"] <= summary["achieved"]
    table = pd.read_csv(tmp_path / "out" / "bound_phases.csv")
    assert {"achieved", "motion_bound", "control_bound", "time_motion", "time_control", "time_slack"} <= set(table)
    out = capsys.readouterr().out
    assert json.loads(out.strip().splitlines()[-1])["bound_share"] == summary["bound_share"]
    # A rollout folder holds the scenario only: re-simulated, the same analysis.
    roll = tmp_path / "rollout"
    roll.mkdir()
    (roll / "scenario.yaml").write_text(dump_scenario(s))
    assert main(["bound", str(roll)]) == 0
    again = json.loads((roll / "bound_summary.json").read_text())
    assert again["time"] == summary["time"]


def test_cli_bound_refuses_a_folder_without_a_run(tmp_path, capsys):
    assert main(["bound", str(tmp_path)]) == 2
    assert "scenario.yaml" in capsys.readouterr().err
    assert main(["bound", str(tmp_path / "missing")]) == 2


def test_motion_limits_follow_the_scenario():
    s = load_scenario("default", "{retimer: {v_max: [1.0], a_max: [2.0]}}")
    lim = motion_limits(s)
    assert np.all(lim.velocity == 1.0) and np.all(lim.acceleration == 2.0)


def test_tool_speed_limit_is_a_property_of_the_task_not_of_the_speed_run():
    from rtvla.analysis.bound.segment import tool_speed_limit

    est = []
    for speed, duration in ((1.0, 9.5), (1.5, 6.5)):
        s = load_scenario("latch", f"{{duration: {duration}, plant: {{kind: lag}}, speed: {{factor: {speed}}}}}")
        est.append(tool_speed_limit(run(s).log, s))
    # place_piece0 allows 0.15 m/s, about 2.5x the demonstration's peak tool speed.
    assert 2.0 < est[0] < 3.0
    assert abs(est[1] / est[0] - 1) < 0.1  # the arm tracks a little differently at each speed
    s = load_scenario("default", "{duration: 1.0, plant: {kind: lag}}")
    assert tool_speed_limit(run(s).log, s) == float("inf")
