"""LagMpc alone and in small loops: ports, timing, estimation, padding, bad input,
fallbacks, back-ends, and the tracking it buys on a lagging servo."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from rtvla.diagrams.scenario import ScenarioError, load_scenario
from rtvla.models.mpc import acados_backend as mpc_acados
from rtvla.models.mpc.controller import (CODE_FALLBACK_FAILED, CODE_HOLD, CODE_OPTIMAL, CODE_PLAN, MpcController,
                                         make_backend)
from rtvla.models.mpc.dense import DenseActiveSetBackend
from rtvla.models.mpc.problem import FAILED, MpcLimits, MpcProblem, MpcWeights
from rtvla.systems.client.lag_mpc import LagMpc
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor

H, TAU, N, NJ = 0.004, 0.15, 10, 2
LIMITS = MpcLimits(lower=[-2.0, -2.0], upper=[2.0, 2.0], velocity=[3.0, 3.0], acceleration=[80.0, 80.0],
                   deviation=[0.45, 0.45])
Q0 = np.array([0.1, -0.2])


def make_mpc(**kw):
    args = dict(num_joints=NJ, horizon=N, period=H, tau=TAU, t_proprio=0.05, limits=LIMITS, initial_q=Q0,
                sample_period=H)
    args.update(kw)
    return LagMpc(**args)


class Spy:
    """A back-end wrapper that records every parameter matrix it is asked to solve."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []

    def reset(self):
        self.inner.reset()

    def solve(self, P, relax=None, which=None, y0_bounds=None):
        self.calls.append(P.copy())
        return self.inner.solve(P, relax, which, y0_bounds)


def spy_mpc(**kw):
    mpc = make_mpc(**kw)
    spy = Spy(mpc.controller.backend)
    mpc.controller.backend = spy
    return mpc, spy


def horizon_source(r, horizon, t_end):
    """A source whose value at tick t_k is [r(t_k), ..., r(t_{k+N})] (the
    executor's output as a sampler at t_k sees it)."""
    times = np.arange(0.0, t_end + 1e-9, H)
    values = np.stack([np.concatenate([r(t + i * H) for i in range(horizon + 1)]) for t in times], axis=1)
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(np.append(times, times[-1] + H),
                                                               np.column_stack([values, values[:, -1]])))


def ramp(t):
    """Rest, a 1.5 rad/s ramp on joint 0 (-1 rad/s on joint 1) from 0.1 s to 0.5 s, rest."""
    s = min(max(t - 0.1, 0.0), 0.4)
    return Q0 + np.array([1.5, -1.0]) * s


def loop(command, t_end=0.8, r=ramp, horizon=N):
    """LagPlant + ProprioSensor + a reference source + ``command`` (a LagMpc,
    or None for command = reference). Returns the log (rows = ticks) and the simulator."""
    b = DiagramBuilder()
    plant = add_lag_plant(b, NJ, TAU, H, initial_q=Q0)
    sensor = add_proprio_sensor(b, NJ, H, H, 0.05, Q0)
    src = b.AddSystem(horizon_source(r, horizon, t_end + 0.1))
    b.Connect(plant.q, sensor.q_true)
    if command is None:
        from pydrake.systems.primitives import MatrixGain
        pick = np.zeros((NJ, (horizon + 1) * NJ))
        pick[:, :NJ] = np.eye(NJ)
        cmd = b.AddSystem(MatrixGain(pick))
        b.Connect(src.get_output_port(), cmd.get_input_port())
        out = cmd.get_output_port()
    else:
        b.AddSystem(command)
        b.Connect(src.get_output_port(), command.GetInputPort("reference"))
        b.Connect(sensor.reading, command.GetInputPort("joint_reading"))
        out = command.GetOutputPort("command")
    b.Connect(out, plant.command)
    logs = {"q": LogVectorOutput(plant.q, b, H), "y": LogVectorOutput(out, b, H),
            "ref": LogVectorOutput(src.get_output_port(), b, H)}
    if command is not None:
        logs["status"] = LogVectorOutput(command.GetOutputPort("status"), b, H)
    sim = Simulator(b.Build())
    sensor.set_initial_q(sim.get_mutable_context(), Q0)
    sim.AdvanceTo(t_end)
    ctx = sim.get_context()
    data = {k: v.FindLog(ctx).data().T for k, v in logs.items()}
    data["t"] = logs["q"].FindLog(ctx).sample_times()
    return data, sim


# ----------------------------------------------------------------- structure

def test_ports_sizes_and_no_feedthrough():
    mpc = make_mpc()
    assert mpc.num_input_ports() == 2 and mpc.num_output_ports() == 2
    assert mpc.GetInputPort("reference").size() == (N + 1) * NJ
    assert mpc.GetInputPort("joint_reading").size() == 1 + NJ
    assert mpc.GetOutputPort("command").size() == NJ
    assert mpc.GetOutputPort("status").size() == len(LagMpc.STATUS_FIELDS) + 2 * NJ
    assert not mpc.HasAnyDirectFeedthrough()
    ctx = mpc.CreateDefaultContext()
    assert ctx.num_continuous_states() == 0
    np.testing.assert_array_equal(mpc.GetOutputPort("command").Eval(ctx), Q0)
    mpc.set_initial_q(ctx, -Q0)
    np.testing.assert_array_equal(mpc.GetOutputPort("command").Eval(ctx), -Q0)
    np.testing.assert_array_equal(mpc.command_history(ctx), np.tile(-Q0, (mpc.estimator.history, 1)))


@pytest.mark.parametrize("kw, match", [
    (dict(horizon=0), "horizon"), (dict(solver_horizon=0), "solver_horizon"), (dict(solve_every=0), "solve_every"),
    (dict(on_invalid_input="ignore"), "on_invalid_input"), (dict(initial_q=[0.0]), "initial_q"),
    (dict(num_joints=3), "limits are for 2 joints"), (dict(backend="cvx"), "unknown MPC back-end"),
])
def test_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        make_mpc(**kw)


# ------------------------------------------------------------------- timing

def test_the_qp_targets_the_tick_its_command_is_applied_at_and_pads_past_the_horizon():
    # The update at t_k sees r_0..r_N for t_k..t_{k+N}; its y_0 is applied at
    # t_{k+1}, so the QP's targets are r_1..r_N, then r_N repeated.
    for M in (N, N + 3):
        mpc, spy = spy_mpc(solver_horizon=M)
        ctx = mpc.CreateDefaultContext()
        ref = np.arange((N + 1) * NJ, dtype=float) * 1e-3
        mpc.GetInputPort("reference").FixValue(ctx, ref)
        mpc.GetInputPort("joint_reading").FixValue(ctx, np.r_[0.0, Q0])
        mpc.EvalUniquePeriodicDiscreteUpdate(ctx)
        P = spy.calls[-1]
        R = ref.reshape(N + 1, NJ)
        expect = np.vstack([R[1:], np.repeat(R[-1:], M + 1 - N, axis=0)])
        np.testing.assert_array_equal(P[:, 3:], expect.T)
        np.testing.assert_array_equal(P[:, 1], Q0)  # y_{-1}, y_{-2}: the rest pose
        np.testing.assert_array_equal(P[:, 2], Q0)


def test_the_estimate_is_the_arm_position_when_the_command_starts_to_act():
    # LagPlant is the MPC's model exactly, so the estimate q_0 made at t_k
    # equals the true q at t_{k+1} to round-off, through the sensor's 50 ms.
    mpc = make_mpc()
    data, _ = loop(mpc, t_end=0.6)
    ns = len(LagMpc.STATUS_FIELDS)
    q_est = data["status"][:, ns + NJ:]  # row k+1 holds the estimate made at t_k
    q = data["q"]
    np.testing.assert_allclose(q_est[2:], q[2:], rtol=0, atol=1e-12)
    assert np.ptp(q[:, 0]) > 0.5  # it moved


def test_the_mpc_tracks_a_lagging_servo_far_better_than_command_equals_reference():
    base, _ = loop(None)
    mpc = make_mpc()
    ours, _ = loop(mpc)
    def rms(d):
        return float(np.sqrt(np.mean((d["ref"][:, :NJ] - d["q"]) ** 2)))
    assert rms(ours) < 0.25 * rms(base), (rms(ours), rms(base))
    # Every command within the limits, and the solves were optima.
    lt = LIMITS.per_tick(H)
    y = np.vstack([np.tile(Q0, (2, 1)), ours["y"]])
    assert np.all(np.abs(np.diff(y, axis=0)) <= lt[3] + 1e-12)
    assert np.all(np.abs(np.diff(y, 2, axis=0)) <= lt[4] + 1e-12)
    ns = len(LagMpc.STATUS_FIELDS)
    assert np.all(ours["status"][1:, ns:ns + NJ] == CODE_OPTIMAL)


# ---------------------------------------------------------------- bad input

def test_nan_in_the_reference_or_the_reading_raises_naming_the_port():
    mpc = make_mpc()
    ctx = mpc.CreateDefaultContext()
    ref = np.tile(Q0, N + 1)
    ref[7] = np.nan
    mpc.GetInputPort("reference").FixValue(ctx, ref)
    mpc.GetInputPort("joint_reading").FixValue(ctx, np.r_[0.0, Q0])
    with pytest.raises(ValueError, match=r"input port 'reference' holds a non-finite value at t = 0\.000000 s: "
                                         r"r_3\[1\] = nan"):
        mpc.EvalUniquePeriodicDiscreteUpdate(ctx)
    mpc.GetInputPort("reference").FixValue(ctx, np.tile(Q0, N + 1))
    mpc.GetInputPort("joint_reading").FixValue(ctx, np.r_[0.0, Q0[0], np.inf])
    with pytest.raises(ValueError, match=r"'joint_reading' .* q\[1\] = inf"):
        mpc.EvalUniquePeriodicDiscreteUpdate(ctx)


def test_hold_mode_brakes_to_rest_within_the_limits():
    mpc = make_mpc(on_invalid_input="hold")
    ctx = mpc.CreateDefaultContext()
    # Moving at 2 rad/s when the reading turns bad.
    lt = LIMITS.per_tick(H)
    hist = mpc.command_history(ctx)
    hist[:] = Q0 + np.outer(np.arange(hist.shape[0]) - hist.shape[0] + 1, [2.0 * H, 0.0])
    mem = ctx.get_discrete_state(2).get_value().copy()
    mem[:hist.size] = hist.ravel()
    ctx.SetDiscreteState(2, mem)
    mpc.GetInputPort("reference").FixValue(ctx, np.tile(Q0, N + 1))
    mpc.GetInputPort("joint_reading").FixValue(ctx, np.r_[0.0, np.nan, 0.0])
    ys = [hist[-2], hist[-1]]
    for k in range(60):
        ctx.SetTime(k * H)
        ctx.SetDiscreteState(mpc.EvalUniquePeriodicDiscreteUpdate(ctx))
        ys.append(mpc.GetOutputPort("command").Eval(ctx).copy())
        status = mpc.GetOutputPort("status").Eval(ctx)
        assert status[0] == CODE_HOLD
    ys = np.array(ys)
    assert np.all(np.abs(np.diff(ys, axis=0)) <= lt[3] + 1e-12)
    assert np.all(np.abs(np.diff(ys, 2, axis=0)) <= lt[4] + 1e-12)
    np.testing.assert_allclose(ys[-1], ys[-2], atol=1e-12)  # at rest
    assert status[5] == 60 * NJ


# ------------------------------------------------------------- other paths

def test_solve_every_third_tick_sends_the_plan_in_between():
    mpc = make_mpc(solve_every=3)
    data, _ = loop(mpc, t_end=0.3)
    ns = len(LagMpc.STATUS_FIELDS)
    codes = data["status"][1:, 0]  # row k+1: the update at t_k
    assert np.all(codes[1::3] == CODE_PLAN) and np.all(codes[2::3] == CODE_PLAN)
    assert np.all(codes[0::3] == CODE_OPTIMAL)
    lt = LIMITS.per_tick(H)
    y = np.vstack([np.tile(Q0, (2, 1)), data["y"]])
    assert np.all(np.abs(np.diff(y, 2, axis=0)) <= lt[4] + 1e-12)
    assert data["status"][-1, ns] in (CODE_PLAN, CODE_OPTIMAL)


class Failing:
    def reset(self):
        pass

    def solve(self, P, relax=None, which=None, y0_bounds=None):
        n = P.shape[0]
        return np.zeros((n, P.shape[1] - 4)), np.full(n, FAILED), np.zeros(n, int)


def test_a_failing_solver_falls_back_to_a_rate_limited_command_within_limits():
    mpc = make_mpc()
    mpc.controller.backend = Failing()
    data, _ = loop(mpc, t_end=0.8)
    lt = LIMITS.per_tick(H)
    y = np.vstack([np.tile(Q0, (2, 1)), data["y"]])
    assert np.all(np.abs(np.diff(y, axis=0)) <= lt[3] + 1e-12)
    assert np.all(np.abs(np.diff(y, 2, axis=0)) <= lt[4] + 1e-12)
    assert np.all((y >= LIMITS.lower) & (y <= LIMITS.upper))
    np.testing.assert_allclose(y[-1], ramp(0.8), atol=0.02)  # it does get there
    ns = len(LagMpc.STATUS_FIELDS)
    assert np.all(data["status"][1:, ns:ns + NJ] == CODE_FALLBACK_FAILED)
    assert data["status"][-1, 4] == (len(data["t"]) - 1) * NJ


def test_a_solve_over_its_time_budget_is_replaced_by_the_fallback():
    pr = MpcProblem(N, H, TAU, MpcWeights())
    ctrl = MpcController(pr, LIMITS, "dense", time_budget=0.0)
    P = pr.params(Q0, Q0, Q0, np.tile(Q0 + 0.3, (N + 1, 1)))
    res = ctrl.solve(P)
    assert np.all(res.codes == CODE_FALLBACK_FAILED)
    lt = LIMITS.per_tick(H)
    assert np.all(np.abs(res.command - Q0) <= lt[4] + 1e-15)  # from rest: one tick of a_max


# ----------------------------------------------------------------- back-ends

def tick_problems(count=150):
    """Parameter matrices of a closed loop through a ramp (realistic problems)."""
    mpc, spy = spy_mpc()
    loop(mpc, t_end=count * H)
    return spy.calls


BACKENDS = ["osqp"] + (["acados"] if mpc_acados.available() else [])


@pytest.mark.parametrize("name", BACKENDS)
def test_back_ends_give_the_same_first_command(name):
    problems = tick_problems()
    pr = MpcProblem(N, H, TAU, MpcWeights())
    dense = MpcController(pr, LIMITS, "dense")
    try:
        other = MpcController(pr, LIMITS, name)
    except Exception as e:  # acados installed but its code generation cannot build here (no compiler)
        if name != "acados":
            raise
        pytest.skip(f"acados is installed but could not build its solver: {e}")
    worst = 0.0
    active = 0
    for P in problems:
        a, b = dense.solve(P), other.solve(P)
        assert np.all(a.codes == CODE_OPTIMAL) and np.all(b.codes == CODE_OPTIMAL)
        worst = max(worst, float(np.max(np.abs(a.command - b.command))))
        active += int(dense.backend.last_iterations.any())
    assert worst <= 1e-5
    assert active >= 5  # some of the problems had active constraints


def test_acados_is_skipped_with_a_clear_message_when_missing(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_acados(name, *args, **kwargs):
        if name == "acados" or name.startswith("acados."):
            raise ImportError("No module named 'acados'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_acados)
    assert not mpc_acados.available()
    pr = MpcProblem(N, H, TAU, MpcWeights())
    with pytest.raises(ImportError, match="comma-deps-acados"):
        make_backend("acados", pr, LIMITS)


def test_the_warm_start_changes_the_work_not_the_answer():
    problems = tick_problems(100)
    pr = MpcProblem(N, H, TAU, MpcWeights())
    warm = DenseActiveSetBackend(pr, LIMITS)
    for P in problems:
        cold = DenseActiveSetBackend(pr, LIMITS)
        a, b = warm.solve(P)[0], cold.solve(P)[0]
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


# ----------------------------------------------------------------- scenario

def test_the_scenario_selects_and_validates_the_mpc():
    from rtvla.diagrams.scenario import validate

    s = load_scenario("default", "{command: {kind: mpc, backend: osqp, horizon: 20, acceleration_limit: "
                                 "[80, 80, 80, 200, 200, 200]}}")
    assert s.command.kind == "mpc" and s.command.horizon == 20
    for bad, match in (("{command: {kind: magic}}", "command.kind"), ("{command: {backend: cvx}}", "command.backend"),
                       ("{command: {solve_every: 0}}", "command.solve_every"),
                       ("{command: {lambda_cmd: -1.0}}", "command.lambda_cmd"),
                       ("{command: {on_invalid_input: ignore}}", "command.on_invalid_input"),
                       ("{command: {deviation_limit: [0.1, -1]}}", "command.deviation_limit")):
        with pytest.raises(ScenarioError, match=match):
            load_scenario("default", bad)
    s = load_scenario("default", "{command: {velocity_limit: [1, 2]}}")  # the length needs the arm
    with pytest.raises(ScenarioError, match="command.velocity_limit"):
        validate(s, num_joints=6)


def test_past_the_end_of_the_plan_the_arm_settles_on_the_last_waypoint():
    data, _ = loop(make_mpc(), t_end=1.5)
    np.testing.assert_allclose(data["q"][-1], ramp(10.0), atol=1e-4)
    np.testing.assert_allclose(data["y"][-1], ramp(10.0), atol=1e-4)


def test_the_scenario_closed_loop_with_the_mpc_runs_and_beats_the_baseline():
    from rtvla.analysis.bench_mpc import run_loop, scenario_for

    log_b, sb, _, _ = run_loop(scenario_for(3.0, "reference", 3.0, plant="lag"))
    log_m, sm, loop_m, _ = run_loop(scenario_for(3.0, "mpc", 3.0, plant="lag"))
    assert isinstance(loop_m.mpc, LagMpc)
    assert sm["tracking_rms"] < 0.3 * sb["tracking_rms"]
    assert log_m["command.n_fallback"].iloc[-1] == 0
    assert {"command.code[0]", "command.q_estimate[5]"} <= set(log_m.columns)


def test_the_scenario_defaults_are_the_models_defaults():
    from rtvla.diagrams.scenario import CommandConfig, PlantConfig

    c = CommandConfig()
    assert c.mpc_weights() == MpcWeights()
    lim, ref = c.mpc_limits(PlantConfig().tau), MpcLimits.for_arm()
    for name in ("lower", "upper", "velocity", "acceleration", "deviation"):
        np.testing.assert_array_equal(getattr(lim, name), getattr(ref, name))


def test_the_osqp_back_end_prints_nothing_on_stdout(capfd):
    # OSQP 1.x printed "Polishing not needed ..." from C on every solve without
    # an active constraint, whatever verbose said: ~15,000 lines in a 10 s run.
    from rtvla.diagrams.closed_loop import run
    from rtvla.diagrams.scenario import load_scenario

    result = run(load_scenario("lag", "{duration: 0.5, command: {kind: mpc, backend: osqp}}"))
    print("python output still reaches stdout")
    out = capfd.readouterr().out
    assert "Polishing" not in out
    assert "python output still reaches stdout" in out
    assert result.summary["tracking_rms"] > 0
