"""Retiming methods (rtvla.models.retiming) and the TemporalRetimer system:
optimality, bounds, untouched waypoints, bad chunks, the handover to the
executor, and the goal on the fixture's abrupt chunks."""

import dataclasses
import logging
import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from scipy.optimize import Bounds, LinearConstraint, minimize

from rtvla.analysis import bench_retimer
from rtvla.analysis.retiming_figure import before_after_figure
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import ScenarioError, load_scenario, validate
from rtvla.models.chunk_plan import resample
from rtvla.models.retiming import (METHODS, AccelSqp, DrakeBackend, InfeasibleRetimingError, OsqpBackend, PaperQp,
                                   RetimingError, RetimingLimits, SolverFailedError, linear_resample, make_method,
                                   path_derivatives)
from rtvla.systems.client.chunk_executor import ChunkExecutor, InvalidChunkError
from rtvla.systems.messages import ActionChunk, SpeedProfile, TimedChunk
from rtvla.systems.server.temporal_retimer import TemporalRetimer, plan_velocity

LIMITS = RetimingLimits()


@pytest.fixture(scope="module")
def fixture():
    return bench_retimer.load_fixture()


def chunks(fixture, kinds=("ramps", "smooth", "abrupt"), every=1):
    sel = np.flatnonzero(np.isin(fixture["kind"], kinds))[::every]
    return [(fixture["waypoints"][k], float(fixture["dt_demo"]) / fixture["speed_factors"][k]) for k in sel]


def abrupt_chunk(H=50, n=6, j=2, at=22, amp=0.06, width=3, dt=0.0125):
    t = np.arange(H) * 0.025
    w = 0.2 * np.sin(np.outer(t, np.linspace(0.5, 1.5, n)) + np.arange(n))
    u = np.clip((np.arange(H) - at) / width, 0, 1)
    w[:, j] += amp * u * u * (3 - 2 * u)
    return w, np.full(H - 1, dt)


# ------------------------------------------------------------------- limits

def test_limits_default_to_the_reference_configuration():
    L = RetimingLimits()
    assert (L.dt_min, L.dt_max, L.lambda_acc, L.lambda_time) == (0.008, 0.025, 10.0, 1.0)
    np.testing.assert_array_equal(L.v_max_for(6), [3.14, 3.14, 3.14, 6.28, 6.28, 6.28])
    np.testing.assert_array_equal(RetimingLimits(v_max=2.0).v_max_for(3), [2.0, 2.0, 2.0])
    assert np.all(np.isinf(RetimingLimits(v_max=None).v_max_for(2)))


@pytest.mark.parametrize("kwargs, field", [
    ({"dt_min": 0.0}, "dt_min"), ({"dt_max": float("nan")}, "dt_max"),
    ({"dt_min": 0.03}, "dt_min"), ({"v_max": [1.0, -1.0]}, r"v_max\[1\]"),
    ({"a_max": [float("inf")]}, r"a_max\[0\]"), ({"lambda_acc": -1.0}, "lambda_acc"),
    ({"lambda_time": 0.0, "lambda_acc": 0.0}, "lambda_time"), ({"lambda_jerk": float("nan")}, "lambda_jerk"),
])
def test_limits_reject_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RetimingLimits(**kwargs)


def test_limits_must_fit_the_chunk_and_a_max_is_required_where_used():
    w, dt = abrupt_chunk(n=2, j=1)
    with pytest.raises(RetimingError, match="v_max has 6 entries but the chunk has 2 joints"):
        PaperQp().retime(w, dt)
    with pytest.raises(RetimingError, match="a_max is required"):
        AccelSqp(RetimingLimits(v_max=3.0, a_max=None)).retime(w, dt)
    with pytest.raises(RetimingError, match="unknown retiming method 'nope'"):
        make_method("nope")
    with pytest.raises(RetimingError, match="keep_duratoin"):
        make_method("accel_sqp", keep_duratoin=False)


# --------------------------------------------------------------- paper's QP

def paper_cost_terms(w, dt_ref, L=LIMITS):
    """Independent of the implementation: the paper's cost in z = 1/dt, and its gradient."""
    zr = 1 / dt_ref
    d2 = w[2:] + w[:-2] - 2 * w[1:-1]
    c = np.concatenate([[0.0], np.sum(d2 * d2, axis=1)])

    def cost(z):
        return L.lambda_time * np.sum((z - zr) ** 2) + L.lambda_acc * np.sum(c * z * z)

    def grad(z):
        return 2 * L.lambda_time * (z - zr) + 2 * L.lambda_acc * c * z
    return zr, c, cost, grad


@pytest.mark.parametrize("lambda_acc", [10.0, 1e5])  # the default weight; one that makes bounds active
def test_paper_qp_meets_its_optimality_conditions_and_matches_two_other_solvers(fixture, lambda_acc):
    L = RetimingLimits(lambda_acc=lambda_acc)
    osqp_qp, clarabel_qp = PaperQp(L), PaperQp(L, backend=DrakeBackend("clarabel"))
    n_active = 0
    for w, dt_ref in chunks(fixture, every=4):
        r = osqp_qp.retime(w, dt_ref)
        # 1. KKT of min f(z) s.t. lo <= z <= hi (velocity limit folded into hi).
        z = 1 / r.step_durations
        zr, c, cost, grad = paper_cost_terms(w, dt_ref, L)
        lo = np.full(z.size, 1 / L.dt_max)
        hi = np.minimum(1 / L.dt_min, np.min(L.v_max_for(6) / np.maximum(np.abs(np.diff(w, axis=0)), 1e-300), axis=1))
        g = grad(z) / np.max(np.abs(2 * L.lambda_time * zr))  # relative to the gradient's scale
        at_lo, at_hi = np.isclose(z, lo, rtol=1e-9), np.isclose(z, hi, rtol=1e-9)
        free = ~(at_lo | at_hi)
        n_active += int((~free).sum())
        assert np.all(z >= lo * (1 - 1e-12)) and np.all(z <= hi * (1 + 1e-12))
        assert np.max(np.abs(g[free]), initial=0.0) < 1e-6
        assert np.all(g[at_lo] >= -1e-6) and np.all(g[at_hi] <= 1e-6)
        # 2. The separable closed form, and Clarabel (interior point), agree to 1e-6.
        np.testing.assert_allclose(r.step_durations, osqp_qp.closed_form(w, dt_ref), rtol=1e-6)
        np.testing.assert_allclose(r.step_durations, clarabel_qp.retime(w, dt_ref).step_durations, rtol=1e-6)
        assert r.objective == pytest.approx(cost(z), rel=1e-12)  # the reported cost is the paper's
    if lambda_acc > 1e3:
        assert n_active > 0  # the bounds were exercised


def test_paper_qp_sets_osqp_up_once_per_chunk_shape_and_reports_its_solve(fixture):
    qp = PaperQp()
    for w, dt_ref in chunks(fixture):
        r = qp.retime(w, dt_ref)
        assert r.status == "solved" and r.iterations > 0 and r.solve_time > 0  # reported; timed by the bench
    assert qp.backend.setups == 1
    w, dt_ref = chunks(fixture)[0]
    qp.retime(w[:20], dt_ref[:19])
    assert qp.backend.setups == 2  # a new shape gets its own solver
    qp.retime(w, dt_ref)
    assert qp.backend.setups == 2


# ---------------------------------------------------------------- accel_sqp

def accel_sqp_cost(w, dt_ref, dt, L=LIMITS):
    """Independent of the implementation: accel_sqp's cost with boundary="reference" (entered at the
    first step's and left at the last step's reference velocity, each through a virtual step as long
    as the step next to it), term by term."""
    m = dt.size
    v = [(w[i + 1] - w[i]) / dt[i] for i in range(m)]
    v_in, v_out = (w[1] - w[0]) / dt_ref[0], (w[-1] - w[-2]) / dt_ref[-1]
    acc = [(v[0] - v_in) / dt[0]]
    acc += [2 * (v[k] - v[k - 1]) / (dt[k - 1] + dt[k]) for k in range(1, m)]
    acc += [(v_out - v[-1]) / dt[-1]]
    jerk = [(acc[p + 1] - acc[p]) / dt[p] for p in range(m)]
    a_max = L.a_max_for(w.shape[1])
    return (L.lambda_time * sum((dt_ref[i] / dt[i] - 1) ** 2 for i in range(m))
            + L.lambda_acc * sum(np.sum((a / a_max) ** 2) for a in acc)
            + L.lambda_jerk * sum(np.sum((j * L.dt_max / a_max) ** 2) for j in jerk))


def sqp_problem(m: AccelSqp, w, dt_ref):
    c = m._setup(w, dt_ref)
    d = np.diff(w, axis=0)
    lo = np.maximum(m.limits.dt_min, np.max(np.abs(d) / m.limits.v_max_for(w.shape[1]), axis=1)) / dt_ref
    hi = m.limits.dt_max / dt_ref
    return (lambda x: m._terms(x, c)[0]), (lambda x: 2 * m._terms(x, c)[2]), lo, hi


@pytest.mark.parametrize("k", [0, 8, 14, 19])  # ramps, smooth, two abrupt
def test_accel_sqp_is_a_kkt_point_and_matches_slsqp(fixture, k):
    w = fixture["waypoints"][k]
    dt_ref = float(fixture["dt_demo"]) / fixture["speed_factors"][k]
    m = AccelSqp(ftol=1e-13, xtol=1e-10, max_iterations=1000)
    r = m.retime(w, dt_ref)
    assert r.status == "solved"
    assert r.objective == pytest.approx(accel_sqp_cost(w, dt_ref, r.step_durations), rel=1e-9)
    f, grad, lo, hi = sqp_problem(m, w, dt_ref)
    x = r.step_durations / dt_ref
    # The gradient is the cost's (central differences).
    e = np.zeros_like(x)
    e[7] = 1e-7
    assert grad(x)[7] == pytest.approx((f(x + e) - f(x - e)) / 2e-7, rel=1e-5)
    # KKT of min f s.t. lo <= x <= hi, dt_ref . x = T: g + nu dt_ref = multipliers of active bounds.
    g = grad(x) / np.max(np.abs(grad(np.ones_like(x))))
    at_lo, at_hi = np.isclose(x, lo, rtol=1e-9), np.isclose(x, hi, rtol=1e-9)
    free = ~(at_lo | at_hi)
    nu = -np.sum(g[free] * dt_ref[free]) / np.sum(dt_ref[free] ** 2)
    lam = g + nu * dt_ref
    assert np.max(np.abs(lam[free])) < 1e-5
    assert np.all(lam[at_lo] >= -1e-5) and np.all(lam[at_hi] <= 1e-5)
    # An independent solver from the same start finds the same cost.
    res = minimize(f, np.ones_like(x), jac=grad, method="SLSQP", bounds=Bounds(lo, hi),
                   constraints=[LinearConstraint(dt_ref[None, :], dt_ref.sum(), dt_ref.sum())],
                   options={"maxiter": 2000, "ftol": 1e-14})
    assert res.success
    assert r.objective <= res.fun * (1 + 1e-6)
    # The default (looser) tolerances land within 0.1 % of that cost.
    assert AccelSqp().retime(w, dt_ref).objective == pytest.approx(r.objective, rel=1e-3)


def test_accel_sqp_keeps_the_duration_or_says_which_it_kept():
    w, dt = abrupt_chunk()
    m = AccelSqp()
    r = m.retime(w, dt)
    assert r.duration == pytest.approx(dt.sum(), rel=1e-12) and r.note == ""
    fast = np.full(dt.size, 0.006)  # 4x a 25 ms demo: below dt_min = 8 ms
    r = m.retime(w, fast)
    assert r.duration >= 0.008 * dt.size * (1 - 1e-12)
    assert "nearest the dt bounds allow" in r.note
    free = AccelSqp(keep_duration=False).retime(w, dt)
    assert free.duration > dt.sum()  # free to slow down
    assert m.backend.setups == 1


def test_accel_sqp_enters_at_v_start():
    w, dt = abrupt_chunk()
    m = AccelSqp()
    v_ref = (w[1] - w[0]) / dt[0]
    slow = m.retime(w, dt, v_start=0.5 * v_ref)
    assert np.linalg.norm((w[1] - w[0]) / slow.step_durations[0] - 0.5 * v_ref) < \
        np.linalg.norm((w[1] - w[0]) / m.retime(w, dt).step_durations[0] - 0.5 * v_ref)
    with pytest.raises(RetimingError, match="v_start must be 6 finite"):
        m.retime(w, dt, v_start=[0.0, 1.0])
    with pytest.raises(RetimingError, match="boundary='reference'"):
        AccelSqp(boundary="free").retime(w, dt, v_start=v_ref)


def test_accel_sqp_halves_peak_acceleration_and_jerk_on_abrupt_chunks(fixture):
    """The bench's goal (goal_accel_sqp_half), at equal total duration (keep_duration)."""
    m = AccelSqp()
    for w, dt_ref in chunks(fixture, ("abrupt",)):
        u = bench_retimer.smoothness(w, dt_ref)
        s = bench_retimer.smoothness(w, m.retime(w, dt_ref).step_durations)
        assert s["peak_acc"] <= 0.5 * u["peak_acc"]
        assert s["peak_jerk"] <= 0.5 * u["peak_jerk"]


# ------------------------------------------------------------ every method

@pytest.fixture(scope="module")
def methods():
    return {name: make_method(name) for name in METHODS}


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_bound_holds_and_the_waypoints_are_untouched(fixture, methods, name):
    L = LIMITS
    for w, dt_ref in chunks(fixture, every=1 if name != "toppra" else 3):
        before = w.copy()
        r = methods[name].retime(w, dt_ref)
        np.testing.assert_array_equal(w, before)  # input not modified
        assert r.waypoints is not w and np.array_equal(r.waypoints, w)  # exactly the same positions
        assert not r.waypoints.flags.writeable and not r.step_durations.flags.writeable
        dt = r.step_durations
        assert dt.shape == (w.shape[0] - 1,) and np.all(np.isfinite(dt))
        if name == "uniform":
            np.testing.assert_array_equal(dt, dt_ref)
            continue
        v = np.abs(np.diff(w, axis=0)) / dt[:, None]
        assert np.all(dt >= L.dt_min) and np.all(v <= L.v_max_for(6) * (1 + 1e-12))
        if name == "toppra":  # time-optimal under v_max and a_max (on the spline): shorter than the reference
            assert r.duration < dt_ref.sum()
            assert np.max(np.abs(path_derivatives(w, dt)["a"]) / L.a_max_for(6)) < 1.02
        else:
            assert np.all(dt <= L.dt_max)
        if name == "accel_sqp":
            assert r.duration == pytest.approx(dt_ref.sum(), rel=1e-12)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_zero_length_steps_and_a_chunk_at_rest_are_fine(methods, name):
    w, dt = abrupt_chunk(H=12, dt=0.0125)
    w[5] = w[4]  # one zero-length step
    w[8:] = w[8]  # a repeated waypoint, four times
    rest = np.tile(w[0], (12, 1))  # a chunk that does not move
    for chunk in (w, rest):
        r = methods[name].retime(chunk, dt)
        assert np.all(np.isfinite(r.step_durations)) and np.all(r.step_durations > 0)
        np.testing.assert_array_equal(r.waypoints, chunk)
    still = methods[name].retime(rest, dt).step_durations
    # Documented: at rest, the reference durations (within the dt bounds); toppra: dt_min, but
    # for the first and last steps, which start and end at the reference speed.
    if name == "toppra":
        np.testing.assert_allclose(still[1:-1], LIMITS.dt_min, rtol=1e-6)
        assert np.all(still[[0, -1]] <= dt[[0, -1]])
    else:
        np.testing.assert_allclose(still, dt, rtol=1e-6)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_a_two_waypoint_chunk_works_and_a_single_waypoint_is_a_clear_error(methods, name):
    w = np.array([[0.0, 0.0], [0.01, -0.02]])
    lim = RetimingLimits(v_max=3.0, a_max=30.0)
    r = make_method(name, lim).retime(w, [0.0125])
    assert r.step_durations.shape == (1,) and np.isfinite(r.step_durations[0])
    with pytest.raises(RetimingError, match="a single waypoint has no step to time"):
        methods[name].retime(np.zeros((1, 6)), [])
    with pytest.raises(RetimingError, match="H >= 2"):
        methods[name](np.zeros((1, 6)), 0.025, [])


@pytest.mark.parametrize("name", sorted(METHODS))
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nan_or_inf_is_a_clear_error(methods, name, bad):
    w, dt = abrupt_chunk(H=10)
    w[3, 4] = bad
    with pytest.raises(RetimingError, match=r"waypoints\[3, 4\] is .*not a finite position"):
        methods[name].retime(w, dt)
    w, dt = abrupt_chunk(H=10)
    dt[2] = bad
    with pytest.raises(RetimingError, match=r"dt_ref\[2\]"):
        methods[name].retime(w, dt)
    with pytest.raises(RetimingError, match=r"speed_factors\[1\]"):
        methods[name](w, 0.025, [1.0, bad] + [1.0] * 7)
    with pytest.raises(RetimingError, match="H-1 = 9"):
        methods[name].retime(w, dt[:5])


@pytest.mark.parametrize("name", ["paper_qp", "accel_sqp"])
def test_infeasible_limits_name_the_step_and_joint(methods, name):
    w, dt = abrupt_chunk(H=10)
    w[6:, 1] += 0.1  # 0.1 rad more in one step: at 3.14 rad/s that needs > 31.8 ms > dt_max
    with pytest.raises(InfeasibleRetimingError, match=r"step 5 moves joint 1 by \+0\.10\d+ rad; at v_max\[1\] = "
                                                      r"3\.14 rad/s it needs 32\.\d+ ms, more than dt_max = 25 ms"):
        methods[name].retime(w, dt)
    # uniform applies no limit; toppra has no dt_max: both give a documented result
    assert np.all(np.isfinite(methods["uniform"].retime(w, dt).step_durations))
    r = methods["toppra"].retime(w, dt)
    assert r.step_durations[5] >= 0.1 / 3.14 * (1 - 1e-6)


def test_a_solver_that_gives_no_answer_is_a_clear_error_or_a_feasible_early_stop(caplog):
    w, dt = abrupt_chunk()
    with pytest.raises(SolverFailedError, match="OSQP could not solve the retiming QP: status 'maximum iter"):
        PaperQp(backend=OsqpBackend(max_iter=1)).retime(w, dt)
    r = AccelSqp(backend=OsqpBackend(max_iter=1)).retime(w, dt)  # every iterate is feasible
    assert r.status == "qp_failed" and "iteration 1" in r.note
    assert r.duration == pytest.approx(dt.sum(), rel=1e-12) and np.all(r.step_durations >= LIMITS.dt_min)
    with caplog.at_level(logging.WARNING, logger="rtvla.systems.server.temporal_retimer"):
        tc, _ = eval_retimer(TemporalRetimer("paper_qp", backend=OsqpBackend(max_iter=1)), make_chunk(w),
                             np.full(49, 2.0))
    assert tc.method == "uniform (fallback: solver failed)" and "maximum iter" in caplog.text


# ------------------------------------------------- the handover to the client

def test_resampling_is_the_executors_and_ends_on_the_last_waypoint(fixture):
    w, dt_ref = chunks(fixture, ("abrupt",))[0]
    r = AccelSqp().retime(w, dt_ref)
    grid, q = r.resample(0.004, t0=2.0)
    np.testing.assert_allclose(q, resample(r.times(2.0), w, grid), rtol=0, atol=0)
    assert resample is linear_resample  # one interpolation, shared by the retimer and the executor
    np.testing.assert_array_equal(q[0], w[0])
    np.testing.assert_array_equal(q[-1], w[-1])
    assert grid[-2] < r.times(2.0)[-1] <= grid[-1]  # no tick beyond the one that reaches the end
    pp = r.trajectory(2.0)
    np.testing.assert_allclose(pp.vector_values(r.times(2.0)).T, w, atol=1e-12)


def test_path_derivatives_are_exact_for_a_quadratic_on_a_nonuniform_grid():
    dt = np.array([0.01, 0.02, 0.015, 0.008, 0.025])
    t = np.concatenate([[0.0], np.cumsum(dt)])
    w = (3.0 * t**2 - t)[:, None]
    D = path_derivatives(w, dt)
    np.testing.assert_allclose(D["a"], 6.0, rtol=1e-9)
    np.testing.assert_allclose(D["j"], 0.0, atol=1e-6)


def make_chunk(w, cid=1, s_start=0.0, t_start=0.0):
    return ActionChunk(chunk_id=cid, request_id=cid, waypoints=w, dt_demo=0.025, s_start=s_start,
                       t_start=t_start, t_request=0.0, t_answer=0.0)


def eval_retimer(r, ch, factors, context=None):
    c = context or r.CreateDefaultContext()
    r.GetInputPort("chunk").FixValue(c, AbstractValue.Make(ch))
    r.GetInputPort("speed_factors").FixValue(c, AbstractValue.Make(SpeedProfile(ch.chunk_id, factors)))
    return r.GetOutputPort("timed_chunk").Eval(c), c


@pytest.mark.parametrize("name", sorted(METHODS))
def test_retimer_system_uses_the_method_and_keeps_the_chunk(name):
    r = TemporalRetimer(name)
    assert [r.get_input_port(i).get_name() for i in range(2)] == ["chunk", "speed_factors"]
    assert r.get_output_port(0).get_name() == "timed_chunk"
    w, _ = abrupt_chunk()
    ch = make_chunk(w)
    tc, _ = eval_retimer(r, ch, np.full(49, 2.0))
    assert isinstance(tc, TimedChunk) and tc.method == name
    np.testing.assert_array_equal(tc.chunk.waypoints, ch.waypoints)  # the chunk as it came
    assert (tc.chunk.chunk_id, tc.chunk.t_start, tc.chunk.s_start) == (ch.chunk_id, ch.t_start, ch.s_start)
    np.testing.assert_allclose(tc.step_durations, make_method(name).retime(w, np.full(49, 0.0125)).step_durations)
    ChunkExecutor(6, 0.004, 15, 2000, 0.25, 0.07, w[0]).validate(tc)  # the client accepts it


def test_retimer_rejects_configuration_errors():
    with pytest.raises(ValueError, match="'qp-that-does-not-exist'"):
        TemporalRetimer("qp-that-does-not-exist")
    with pytest.raises(ValueError, match="dt_min"):
        TemporalRetimer("paper_qp", RetimingLimits(dt_min=0.03))
    with pytest.raises(ValueError, match="tolerence"):
        TemporalRetimer("accel_sqp", tolerence=1.0)
    r = TemporalRetimer("paper_qp")
    w, _ = abrupt_chunk(H=10)
    with pytest.raises(ValueError, match="needs 9 speed factors"):
        r.retime(make_chunk(w), np.ones(5))
    with pytest.raises(ValueError, match=r"speed_factors\[0\]"):
        r.retime(make_chunk(w), np.r_[0.0, np.ones(8)])


def test_a_nonfinite_chunk_goes_out_unretimed_and_the_executor_rejects_it():
    r = TemporalRetimer("accel_sqp")
    w, _ = abrupt_chunk(H=10)
    w[4, 2] = np.nan
    tc, _ = eval_retimer(r, make_chunk(w), np.full(9, 2.0))
    assert tc.method == "uniform (fallback: non-finite waypoints)"
    np.testing.assert_array_equal(tc.step_durations, np.full(9, 0.0125))
    with pytest.raises(InvalidChunkError, match=r"waypoints\[4, 2\] is .*nan"):
        ChunkExecutor(6, 0.004, 15, 500, 0.25, 0.07, np.zeros(6)).validate(tc)
    one, _ = eval_retimer(r, make_chunk(w[:1]), np.zeros(0))
    assert one.method == "uniform (fallback: fewer than 2 waypoints)" and one.step_durations.size == 0
    with pytest.raises(InvalidChunkError, match="H >= 2"):
        ChunkExecutor(6, 0.004, 15, 500, 0.25, 0.07, np.zeros(6)).validate(one)


def test_infeasible_limits_fall_back_to_the_squeeze_with_a_warning(caplog):
    r = TemporalRetimer("paper_qp")
    w, _ = abrupt_chunk(H=10)
    w[6:, 1] += 0.1
    with caplog.at_level(logging.WARNING, logger="rtvla.systems.server.temporal_retimer"):
        tc, _ = eval_retimer(r, make_chunk(w, cid=7), np.full(9, 2.0))
    assert tc.method == "uniform (fallback: infeasible limits)"
    np.testing.assert_array_equal(tc.step_durations, np.full(9, 0.0125))
    assert "chunk 7" in caplog.text and "step 5 moves joint 1" in caplog.text


def test_a_chunk_is_entered_at_the_velocity_of_the_chunk_it_continues():
    w, _ = abrupt_chunk(H=50)
    r = TemporalRetimer("accel_sqp")
    first = make_chunk(w[:30], cid=1)
    tc1, c = eval_retimer(r, first, np.full(29, 2.0))
    # The second chunk starts 10 demo steps into the first (the prefix end).
    second = make_chunk(w[10:], cid=2, s_start=10 * 0.025, t_start=tc1.times[10])
    tc2, _ = eval_retimer(r, second, np.full(39, 2.0), context=c)
    v_plan = plan_velocity(tc1, second.s_start)
    np.testing.assert_allclose(v_plan, (w[11] - w[10]) / tc1.step_durations[10])
    expected = AccelSqp().retime(second.waypoints, np.full(39, 0.0125), v_start=v_plan)
    np.testing.assert_allclose(tc2.step_durations, expected.step_durations)
    again, _ = eval_retimer(r, second, np.full(39, 2.0), context=c)
    np.testing.assert_array_equal(again.step_durations, tc2.step_durations)  # same answer for the same chunk
    blind, _ = eval_retimer(TemporalRetimer("accel_sqp", splice_aware=False), second, np.full(39, 2.0))
    np.testing.assert_allclose(blind.step_durations,
                               AccelSqp().retime(second.waypoints, np.full(39, 0.0125)).step_durations)


@pytest.mark.parametrize("method", ["paper_qp", "accel_sqp"])
def test_closed_loop_with_the_retimer_never_holds_and_rejects_nothing(method):
    ep = run(load_scenario("default", f"{{plant: {{kind: lag}}, duration: 3.0, speed: {{factor: 2.0}}, "
                                      f"retimer: {{method: {method}}}}}"))
    s = ep.summary
    assert s["n_chunks"] >= 5 and s["n_rejected_chunks"] == 0
    assert (ep.chunks["method"] == method).all()
    first_splice = ep.chunks["t_splice"].min()
    log = ep.log[ep.log["time"] > first_splice + 0.01]
    assert (log["executor.holding"] == 0).all()  # never ran out of plan at a chunk's end
    # A splice starts the chunk at the prefix end: no jump beyond the scripted policy's chord
    # error at a corner of the ramps demonstration (a few mrad), whatever the retiming.
    assert ep.chunks.drop_duplicates("chunk_id")["jump"].max() < 5e-3


# ---------------------------------------------------------- scenario, fixture

def test_retimer_config_gives_the_limits_and_validates_its_fields():
    s = load_scenario("default", "{retimer: {method: accel_sqp, keep_duration: false, a_max: [20.0]}}")
    assert s.retimer.limits() == dataclasses.replace(RetimingLimits(), a_max=(20.0,))
    assert s.retimer.options() == {"splice_aware": True, "keep_duration": False}
    r = TemporalRetimer(s.retimer.method, limits=s.retimer.limits(), **s.retimer.options())
    assert r.limits.a_max == (20.0,) and not r._method.keep_duration
    for text, field in (("{retimer: {dt_min: 0.03}}", "retimer.dt_min"),
                        ("{retimer: {dt_max: -1.0}}", "retimer.dt_max"),
                        ("{retimer: {lambda_acc: -1.0}}", "retimer.lambda_acc"),
                        ("{retimer: {v_max: [1.0, 0.0]}}", "retimer.v_max"),
                        ("{retimer: {method: magic}}", "retimer.method")):
        with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
            load_scenario("default", text)
    s = load_scenario("default", "{retimer: {v_max: [1.0, 2.0]}}")
    with pytest.raises(ScenarioError, match=r"retimer\.v_max must have 0 \(default\), 1 or 6"):
        validate(s, num_joints=6)


def test_the_fixture_is_small_and_is_what_generate_chunks_makes(fixture):
    assert bench_retimer.FIXTURE.stat().st_size < 100_000
    fresh = bench_retimer.generate_chunks(0)
    for k in ("waypoints", "speed_factors"):
        np.testing.assert_allclose(fixture[k], fresh[k], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fixture["kind"], fresh["kind"])
    assert fixture["waypoints"].shape == (24, 50, 6)
    dt_ref = float(fixture["dt_demo"]) / fixture["speed_factors"]
    assert dt_ref.min() >= 0.010 - 1e-12 and dt_ref.max() <= 0.018 + 1e-12  # dt_ref 10-18 ms (docs/design.md)


def test_bench_reports_its_headline_figures(fixture, capsys):
    small = {k: (v[[0, 6, 12]] if isinstance(v, np.ndarray) and v.ndim else v) for k, v in fixture.items()}
    variants = [v for v in bench_retimer.VARIANTS if v[0] != "paper_qp@deg"]
    res = bench_retimer.run(small, repeat=1, variants=variants)
    bench_retimer.print_tables(small, res)
    js = bench_retimer.summarize(small, res, 1)
    assert "accel_sqp" in capsys.readouterr().out
    for key in ("paper_qp_solve_ms_median", "paper_qp_solve_ms_p99", "accel_sqp_abrupt_peak_acc_ratio",
                "accel_sqp_abrupt_peak_jerk_ratio", "toppra_duration_ratio", "goal_paper_qp_1ms",
                "goal_accel_sqp_half"):
        assert key in js and not (isinstance(js[key], float) and math.isnan(js[key]))
    assert js["n_abrupt"] == 1 and js["goal_accel_sqp_half"]


def test_the_figure_is_written(tmp_path):
    path = before_after_figure(tmp_path / "fig.png", overrides="{plant: {kind: lag}, duration: 1.5, "
                                                               "speed: {factor: 2.0}}")
    assert path.stat().st_size > 10_000 and path.read_bytes()[:4] == b"\x89PNG"


def test_linear_resample_interpolates_and_holds_at_the_ends():
    rng = np.random.default_rng(4)
    times = np.cumsum(rng.uniform(0.005, 0.03, 20))
    values = rng.normal(size=(20, 3))
    grid = np.concatenate([[times[0] - 0.1], np.sort(rng.uniform(times[0], times[-1], 200)), times,
                           [times[-1] + 0.1]])
    out = linear_resample(times, values, grid)
    for j in range(3):  # np.interp holds the end values outside the range too
        np.testing.assert_allclose(out[:, j], np.interp(grid, times, values[:, j]), rtol=0, atol=1e-12)
    at_knots = linear_resample(times, values, times)
    np.testing.assert_array_equal(at_knots[:-1], values[:-1])  # every knot but the last exactly (a = 0)
    np.testing.assert_allclose(at_knots[-1], values[-1], rtol=1e-15, atol=1e-15)  # v[-2] + 1 * (v[-1] - v[-2])
    with pytest.raises(ValueError, match="at least 2 samples"):
        linear_resample(times[:1], values[:1], grid)
