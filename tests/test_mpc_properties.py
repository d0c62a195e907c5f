"""Property tests of the MPC's QP and its safety logic: hypothesis (2,000 random
problems, each against an independent solve) and a seeded numpy loop (30,720
random problems, limits only); and the fallback driven alone (hypothesis).

Every random problem -- reference, state, previous commands, limits, weights,
horizon, time constant; infeasible ones on purpose (previous commands moving
faster than the limits, a state far from the last command, references outside
the range) -- is solved by ``MpcController`` (dense back-end) and checked:

- the command is always inside the position range, inside the velocity and
  acceleration intervals whenever those can be honoured after the range (the
  documented priority), and inside the deviation bound when the full QP was
  solved;
- a solved plan honours every constraint over the whole horizon;
- on feasible problems the command matches an *independent* solve of the
  paper's QP (uncondensed, Clarabel; ``tests/_mpc_reference.py``) to 1e-5, with
  an objective no worse; problems the independent solver finds infeasible are
  never reported optimal; a relaxed solve matches the independent relaxed QP.
"""

from __future__ import annotations

import collections
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _mpc_reference import ReferenceQp
from rtvla.models.mpc.controller import (CODE_FALLBACK_FAILED, CODE_FALLBACK_INFEASIBLE, CODE_OPTIMAL,
                                         CODE_RELAXED, MpcController, safe_step)
from rtvla.models.mpc.problem import MpcLimits, MpcProblem, MpcWeights

H = 0.004
WEIGHTS = (MpcWeights(), MpcWeights(cmd=0.5, lag=0.5, delta=1.0, delta2=0.0, terminal=0.0),
           MpcWeights(cmd=0.0, lag=0.0, delta=0.0, delta2=0.0, terminal=10.0),
           MpcWeights(cmd=1e-3, lag=0.0, delta=20.0, delta2=200.0, terminal=1.0))
TAUS = (0.05, 0.15, 0.4)
HORIZONS = (1, 2, 3, 6, 15, 20)
SEEN = collections.Counter()
_REFERENCE = {}
_PROBLEMS = {}


@st.composite
def joint(draw):
    # The values come from a numpy generator seeded by hypothesis (drawing a
    # dozen floats per joint through hypothesis costs more than the solves);
    # hypothesis chooses the structure: which values sit exactly on a bound
    # (the degenerate cases a random float never hits) and whether the
    # previous commands and the state break the limits.
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    wild, on_range, on_rate, on_dev, flat = (draw(st.booleans()) for _ in range(5))
    qmin = rng.uniform(-3.0, 0.0)
    qmax = qmin + rng.uniform(0.05, 3.0)
    v, a, d = rng.uniform(0.1, 8.0), rng.uniform(1.0, 400.0), rng.uniform(0.005, 1.0)
    y1 = qmax if on_range else qmin + (qmax - qmin) * rng.uniform()
    vel = (1.0 if on_rate else rng.uniform(-1.0, 1.0)) * H * v * (3.0 if wild else 1.0)
    y2 = y1 - vel
    q0 = y1 - (d if on_dev else rng.uniform(-1.0, 1.0) * d * (3.0 if wild else 1.0))
    r0 = qmax + 0.1 if on_range else rng.uniform(qmin - 0.3, qmax + 0.3)
    slope = 0.0 if flat else rng.uniform(-4.0, 4.0)
    step = 0.0 if flat else rng.uniform(-0.2, 0.2)
    return dict(qmin=qmin, qmax=qmax, v=v, a=a, d=d, y1=y1, y2=y2, q0=q0, r0=r0, slope=slope, step=step)


@st.composite
def cases(draw):
    return dict(N=draw(st.sampled_from(HORIZONS)), w=draw(st.sampled_from(range(len(WEIGHTS)))),
                tau=draw(st.sampled_from(TAUS)), joints=[draw(joint()), draw(joint())])


def _setup(case):
    N, w, tau = case["N"], WEIGHTS[case["w"]], case["tau"]
    key = (N, case["w"], tau)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = MpcProblem(N, H, tau, w)
        _REFERENCE[key] = ReferenceQp(N, _PROBLEMS[key].a, w)
    pr, ref = _PROBLEMS[key], _REFERENCE[key]
    J = case["joints"]
    lim = MpcLimits(lower=[j["qmin"] for j in J], upper=[j["qmax"] for j in J], velocity=[j["v"] for j in J],
                    acceleration=[j["a"] for j in J], deviation=[j["d"] for j in J])
    k = np.arange(N + 1)
    r = np.column_stack([j["r0"] + j["slope"] * H * k + j["step"] * (k >= N // 2) for j in J])
    P = pr.params([j["q0"] for j in J], [j["y1"] for j in J], [j["y2"] for j in J], r)
    return pr, ref, lim, P


def _interval_check(y, lo, hi, scale):
    return lo - 1e-12 * scale <= y <= hi + 1e-12 * scale


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(cases())
def test_commands_honour_the_limits_and_match_an_independent_qp(case):
    pr, ref, lim, P = _setup(case)
    ctrl = MpcController(pr, lim, "dense")
    res = ctrl.solve(P)
    qmin, qmax, d, V, A = lim.per_tick(H)
    viol = pr.violation(res.plan, P, (qmin, qmax, d, V, A))
    viol_hard = pr.violation(res.plan, P, (qmin, qmax, d, V, A), relax=np.ones(2, bool))
    for j in range(2):
        y = res.command[j]
        q0, y1, y2 = P[j, 0], P[j, 1], P[j, 2]
        code = int(res.codes[j])
        scale = 1.0 + abs(y1)
        # Priority: the range always ...
        assert qmin[j] <= y <= qmax[j]
        # ... then velocity, then acceleration, as far as the ones before allow.
        lo, hi = max(qmin[j], y1 - V[j]), min(qmax[j], y1 + V[j])
        if lo <= hi:
            assert _interval_check(y, y1 - V[j], y1 + V[j], scale), (code, y, y1, V[j])
            ext = 2 * y1 - y2
            if max(lo, ext - A[j]) <= min(hi, ext + A[j]):
                assert _interval_check(y, ext - A[j], ext + A[j], scale), (code, y, ext, A[j])
        if code == CODE_OPTIMAL:
            assert _interval_check(y, q0 - d[j], q0 + d[j], scale)
            assert viol[j].max() <= 1e-8, viol[j]
        if code == CODE_RELAXED:
            assert viol_hard[j].max() <= 1e-8, viol_hard[j]
        # The independent solve.
        args = (q0, y1, y2, P[j, 3:], qmin[j], qmax[j], d[j], V[j], A[j])
        status, y_ref = ref.solve(*args)
        if status == "ok":
            SEEN["feasible"] += 1
            assert code == CODE_OPTIMAL, f"the independent solver found an optimum, we gave code {code}"
            assert abs(y - y_ref[0]) <= 1e-5, (y, y_ref[0])
            f_ours, f_ref = pr.objective(res.plan[j], P[j])[0], pr.objective(y_ref, P[j])[0]
            assert f_ours <= f_ref + 1e-7 * (1.0 + abs(f_ref)), (f_ours, f_ref)
        elif status == "infeasible":
            SEEN["infeasible"] += 1
            assert code != CODE_OPTIMAL
            if code == CODE_RELAXED:
                status2, y_ref2 = ref.solve(*args, relax=True)
                if status2 == "ok":
                    SEEN["relaxed"] += 1
                    assert abs(y - y_ref2[0]) <= 1e-5, (y, y_ref2[0])
            elif code == CODE_FALLBACK_INFEASIBLE:
                SEEN["fallback"] += 1
        assert code != CODE_FALLBACK_FAILED, "the dense solver failed"


def test_the_random_problems_covered_feasible_and_infeasible_cases():
    if not SEEN:
        pytest.skip("runs after the property test of this file")
    assert SEEN["feasible"] >= 1000 and SEEN["infeasible"] >= 300
    assert SEEN["relaxed"] >= 100 and SEEN["fallback"] >= 100


def test_priority_when_the_hard_limits_conflict():
    # Moving up at the velocity limit 0.1 rad below q_max, with an acceleration
    # limit too small to stop in time: the range wins, then the velocity limit;
    # the acceleration limit gives way.
    lim = MpcLimits(lower=[-1.0], upper=[1.0], velocity=[2.0], acceleration=[10.0], deviation=[0.3])
    lt = lim.per_tick(H)
    V = lt[3][0]
    y1 = np.array([1.0 - 0.5 * V])
    y2 = y1 - V
    y = safe_step(np.array([5.0]), y1, y2, lt)
    assert y[0] == 1.0  # the range
    ext = 2 * y1 - y2
    assert y[0] < ext[0] - lt[4][0]  # the acceleration limit given up for it
    # Previous commands faster than the velocity limit: velocity before acceleration.
    y2 = y1 - 3 * V
    y1b = np.array([0.0])
    y = safe_step(np.array([0.5]), y1b, y1b - 3 * V, lt)
    assert abs(y[0] - y1b[0]) <= V + 1e-15
    # The deviation bound is honoured last, where the hard limits allow.
    y = safe_step(np.array([0.0]), np.array([0.0]), np.array([0.0]), lt, q0=np.array([0.9]))
    assert abs(y[0]) <= lt[4][0] + 1e-15  # can't reach q0 - d = 0.6 in one tick from rest


def test_the_controller_relaxes_the_deviation_bound_before_the_hard_limits():
    # The state estimate jumped 0.5 rad away from the last command (a bump):
    # no command reachable within the rate limits is within d_max of it.
    pr = MpcProblem(10, H, 0.15, MpcWeights())
    lim = MpcLimits(lower=[-2.0], upper=[2.0], velocity=[3.0], acceleration=[80.0], deviation=[0.2])
    ctrl = MpcController(pr, lim)
    P = pr.params([0.5], [0.0], [0.0], np.zeros((11, 1)))
    res = ctrl.solve(P)
    assert res.codes[0] == CODE_RELAXED
    lt = lim.per_tick(H)
    assert pr.violation(res.plan, P, lt, relax=np.ones(1, bool)).max() <= 1e-9
    assert abs(res.command[0]) <= lt[4][0] + 1e-12  # from rest: the acceleration limit
    # Hard limits infeasible over the horizon: moving at the velocity limit
    # towards q_max from too close to brake -> the fallback brakes.
    V, A = lt[3][0], lt[4][0]
    y1 = 2.0 - 2 * V
    P = pr.params([y1], [y1], [y1 - V], np.full((11, 1), 2.0))
    res = ctrl.solve(P)
    assert res.codes[0] == CODE_FALLBACK_INFEASIBLE
    assert res.command[0] <= 2.0 and abs(res.command[0] - y1) <= V + 1e-15
    assert abs(res.command[0] - 2 * y1 + (y1 - V)) <= A + 1e-15


def test_weights_that_leave_the_last_command_free_are_rejected():
    with pytest.raises(ValueError, match="at least one of"):
        MpcWeights(cmd=0.0, lag=0.0, delta=0.0, delta2=0.0, terminal=0.0)
    with pytest.raises(ValueError, match="lag"):
        MpcWeights(lag=-1.0)
    with pytest.raises(ValueError, match="lower must be < upper"):
        MpcLimits(lower=[1.0], upper=[1.0], velocity=[1.0], acceleration=[1.0], deviation=[1.0])
    with pytest.raises(ValueError, match="velocity"):
        MpcLimits(lower=[0.0], upper=[1.0], velocity=[math.nan], acceleration=[1.0], deviation=[1.0])


def test_the_c_kernel_and_the_numpy_implementation_agree():
    # The same algorithm twice (rtvla.models.mpc.c_kernel and DenseActiveSetBackend._gi):
    # the same codes and commands to round-off, through warm-started sequences.
    from rtvla.models.mpc import c_kernel

    if c_kernel.load() is None:
        pytest.skip("no C compiler: only the numpy implementation is available")
    rng = np.random.default_rng(11)
    worst, compared = 0.0, 0
    for trial in range(150):
        N = int(rng.choice(HORIZONS))
        pr = MpcProblem(N, H, float(rng.choice(TAUS)), WEIGHTS[int(rng.integers(len(WEIGHTS)))])
        qmin = rng.uniform(-3, 0, 3)
        lim = MpcLimits(qmin, qmin + rng.uniform(0.05, 3, 3), rng.uniform(0.1, 8, 3), rng.uniform(1, 400, 3),
                        rng.uniform(0.005, 1, 3))
        lt = lim.per_tick(H)
        c_ctrl = MpcController(pr, lim, "dense", kernel="c")
        np_ctrl = MpcController(pr, lim, "dense", kernel="numpy")
        assert c_ctrl.backend.kernel == "c" and np_ctrl.backend.kernel == "numpy"
        y1 = rng.uniform(lim.lower, lim.upper)
        y2 = y1 - rng.uniform(-1, 1, 3) * lt[3] * (3 if trial % 3 == 0 else 1)
        slope = rng.normal(0, 2, 3)
        for k in range(4):  # consecutive ticks: the warm start is exercised
            q0 = y1 + rng.normal(0, 0.5, 3) * lim.deviation
            r = rng.uniform(lim.lower - 0.2, lim.upper + 0.2) + np.outer(np.arange(N + 1) * H, slope)
            P = pr.params(q0, y1, y2, r)
            a, b = c_ctrl.solve(P), np_ctrl.solve(P)
            np.testing.assert_array_equal(a.codes, b.codes)
            worst = max(worst, float(np.max(np.abs(a.command - b.command))))
            compared += 3
            y2, y1 = y1, a.command
    assert worst <= 1e-9 and compared == 1800


# Found by the property below (then hypothesis shrank for minutes on every
# failure): the former fallback's last steps onto its goal exceeded the
# acceleration limit by up to 12.5 % (a continuous-time braking rule in a
# discrete loop). These three were its fixed cases; all three failed that way.
@pytest.mark.parametrize("start, beyond, side, v0", [(0.5, 1.0, -1.0, 0.0), (0.2, 0.05, 1.0, 1.0),
                                                     (0.9, 2.5, -1.0, -0.7)])
def test_the_fallback_steering_at_a_target_beyond_the_range_honours_every_limit(start, beyond, side, v0):
    """Drive ``safe_step`` alone, tick after tick, at a target outside the
    joint range: the command stays in the range and within the velocity and
    acceleration limits all the way to rest. Without its clip of the target
    into the range it steered at the limit and stopped there at several
    times the acceleration limit."""
    h = 0.004
    limits = MpcLimits.for_arm()
    qmin, qmax, d, V, A = limits.per_tick(h)
    n = qmin.size
    # Anywhere in the range, moving at up to the velocity limit, but at least
    # the braking distance from the edges (else no command can honour both).
    brake = V * V / (2 * A) + 2 * V
    y1 = qmin + brake + start * (qmax - qmin - 2 * brake)
    step = v0 * V
    y2 = y1 - step
    target = np.where(side > 0, qmax + beyond, qmin - beyond)
    ticks = [y2, y1]
    for _ in range(4000):
        ticks.append(safe_step(target, ticks[-1], ticks[-2], (qmin, qmax, np.full(n, np.inf), V, A)))
    y = np.array(ticks)
    tol = 1e-9
    assert np.all(y[2:] >= qmin - tol) and np.all(y[2:] <= qmax + tol)
    assert np.all(np.abs(np.diff(y, axis=0)) <= V + tol)
    assert np.all(np.abs(np.diff(y, 2, axis=0)) <= A + tol)
    goal = np.clip(target, qmin, qmax)
    assert np.allclose(y[-1], goal) and np.allclose(y[-1], y[-2])  # at rest on the range's edge


def _stopping_distance(speed, A):
    """The least distance (>= 0) a command moving ``speed`` per tick needs to
    stop with steps changing by at most ``A``: ``sum_j max(speed - j A, 0)``."""
    k = np.floor(speed / A)
    return k * speed - A * k * (k + 1) / 2


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), at_speed=st.booleans(), at_edge=st.booleans(),
       where=st.sampled_from(("inside", "far_outside", "on_an_edge", "here")))
def test_the_fallback_driven_alone_keeps_range_velocity_and_acceleration_to_rest(seed, at_speed, at_edge, where):
    """From any state within the limits from which the command can still stop
    inside the range, ``safe_step`` driven alone tick after tick at a target
    (inside the range, far outside it, on an edge, or where it is now) keeps
    the range, the velocity and the acceleration limits every tick and comes
    to rest on the target clipped into the range. 64 joints per example, each
    with its own limits (per tick: V up to 50 A, so up to ~50 ticks of braking)."""
    rng = np.random.default_rng(seed)
    n = 64
    qmin = rng.uniform(-3.0, 0.0, n)
    qmax = qmin + rng.uniform(0.05, 3.0, n)
    V = rng.uniform(0.002, 0.03, n)
    A = V * rng.uniform(0.02, 1.0, n)
    v = V * (rng.choice([-1.0, 1.0], n) if at_speed else rng.uniform(-1.0, 1.0, n))
    stop = _stopping_distance(np.abs(v), A)
    # A state that can stop inside the range: its stopping distance fits ahead of it.
    lo = np.where(v < 0, qmin + stop, qmin)
    hi = np.where(v > 0, qmax - stop, qmax)
    ok = lo <= hi
    v = np.where(ok, v, 0.0)  # a range too short to brake in: start at rest
    lo, hi = np.where(ok, lo, qmin), np.where(ok, hi, qmax)
    y1 = np.where(v > 0, hi, lo) if at_edge else lo + (hi - lo) * rng.uniform(size=n)
    y2 = y1 - v
    target = {"inside": qmin + (qmax - qmin) * rng.uniform(size=n),
              "far_outside": np.where(rng.uniform(size=n) < 0.5, qmin - rng.uniform(0.01, 10.0, n),
                                      qmax + rng.uniform(0.01, 10.0, n)),
              "on_an_edge": np.where(rng.uniform(size=n) < 0.5, qmin, qmax), "here": y1.copy()}[where]
    limits_tick = (qmin, qmax, np.full(n, np.inf), V, A)
    ticks = [y2, y1]
    bound = int(np.max((qmax - qmin) / V + 2 * V / A)) + 10  # cruise the range, brake twice, settle
    for _ in range(bound):
        ticks.append(safe_step(target, ticks[-1], ticks[-2], limits_tick))
    y = np.array(ticks)
    rel = 1e-9  # float round-off only, relative to each limit
    tol = 1e-12 * (1.0 + np.abs(y).max())
    assert np.all(y[2:] >= qmin - tol) and np.all(y[2:] <= qmax + tol)
    assert np.all(np.abs(np.diff(y, axis=0)) <= V * (1 + rel) + tol)
    assert np.all(np.abs(np.diff(y, 2, axis=0)) <= A * (1 + rel) + tol)
    goal = np.clip(target, qmin, qmax)
    np.testing.assert_allclose(y[-1], goal, rtol=0, atol=1e-9)
    np.testing.assert_allclose(y[-1], y[-2], rtol=0, atol=1e-12)


def _random_joints(rng, n):
    """``n`` random joints as in ``joint`` (limits, state, previous commands,
    reference), with the degenerate cases drawn per joint: a command exactly
    on the range's edge or the velocity limit, a state exactly d_max away,
    previous commands 3x too fast and a state 3x too far ("wild"), a flat reference."""
    wild, on_range, on_rate, on_dev, flat = (rng.uniform(size=(5, n)) < 0.3)
    qmin = rng.uniform(-3.0, 0.0, n)
    qmax = qmin + rng.uniform(0.05, 3.0, n)
    v, a, d = rng.uniform(0.1, 8.0, n), rng.uniform(1.0, 400.0, n), rng.uniform(0.005, 1.0, n)
    y1 = np.where(on_range, qmax, qmin + (qmax - qmin) * rng.uniform(size=n))
    vel = np.where(on_rate, 1.0, rng.uniform(-1.0, 1.0, n)) * H * v * np.where(wild, 3.0, 1.0)
    q0 = y1 - np.where(on_dev, d, rng.uniform(-1.0, 1.0, n) * d * np.where(wild, 3.0, 1.0))
    r0 = np.where(on_range, qmax + 0.1, rng.uniform(qmin - 0.3, qmax + 0.3))
    slope = np.where(flat, 0.0, rng.uniform(-4.0, 4.0, n))
    step = np.where(flat, 0.0, rng.uniform(-0.2, 0.2, n))
    limits = MpcLimits(lower=qmin, upper=qmax, velocity=v, acceleration=a, deviation=d)
    return limits, q0, y1, y1 - vel, r0, slope, step


def test_commands_keep_every_limit_over_ten_thousand_random_problems():
    """>= 10,000 random problems (a seeded numpy loop: 160 solves of 64 joints,
    every horizon, weight set and time constant; the problem structure is
    ``_random_joints``'s), each followed by two warm-started ticks that send the
    command: every command is inside the range; inside the velocity and then
    the acceleration interval whenever those can be honoured after the range
    (the documented priority, which the fallback and the final projection
    keep); inside the deviation bound whenever the full QP was solved, whose
    plan then honours every constraint over the horizon, as a relaxed plan
    honours the hard ones."""
    rng = np.random.default_rng(20261220)
    n, problems, codes_seen = 64, 0, collections.Counter()
    for trial in range(160):
        N, w, tau = HORIZONS[trial % len(HORIZONS)], trial % len(WEIGHTS), TAUS[(trial // 7) % len(TAUS)]
        pr = _PROBLEMS.setdefault((N, w, tau), MpcProblem(N, H, tau, WEIGHTS[w]))
        lim, q0, y1, y2, r0, slope, step = _random_joints(rng, n)
        ctrl = MpcController(pr, lim, "dense")
        qmin, qmax, d, V, A = lt = lim.per_tick(H)
        k = np.arange(N + 1)[:, None]
        for tick in range(3):
            r = r0 + slope * H * (k + tick) + step * (k + tick >= N // 2)
            P = pr.params(q0, y1, y2, r)
            res = ctrl.solve(P)
            y, codes = res.command, res.codes
            scale = 1e-12 * (1.0 + np.abs(y1))
            assert np.all((y >= qmin) & (y <= qmax))
            vlo, vhi = np.maximum(qmin, y1 - V), np.minimum(qmax, y1 + V)
            can_v = vlo <= vhi
            assert np.all(~can_v | (np.abs(y - y1) <= V + scale))
            ext = 2 * y1 - y2
            can_a = can_v & (np.maximum(vlo, ext - A) <= np.minimum(vhi, ext + A))
            assert np.all(~can_a | (np.abs(y - ext) <= A + scale))
            opt, rel = codes == CODE_OPTIMAL, codes == CODE_RELAXED
            assert np.all(~opt | (np.abs(y - q0) <= d + scale))
            viol = pr.violation(res.plan, P, lt)
            viol_hard = pr.violation(res.plan, P, lt, relax=np.ones(n, bool))
            assert viol[opt].max(initial=0.0) <= 1e-8 and viol_hard[rel].max(initial=0.0) <= 1e-8
            assert not np.any(codes == CODE_FALLBACK_FAILED), "the dense solver failed"
            codes_seen.update(codes.tolist())
            problems += n
            # The next tick: the arm moved through the lag model, the command was sent.
            q0 = pr.a * q0 + (1 - pr.a) * y
            y2, y1 = y1, y
    assert problems >= 10000
    # Every path was exercised: solved, relaxed, fallback (infeasible hard limits).
    assert codes_seen[CODE_OPTIMAL] >= 3000 and codes_seen[CODE_RELAXED] >= 300
    assert codes_seen[CODE_FALLBACK_INFEASIBLE] >= 300, codes_seen
