"""The ``mpc_failure`` fault (the MPC back-end errs or times out on a servo
tick: the tick gets the braking fallback) and the episode's ``limit_violations``."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import ScenarioError, load_scenario
from rtvla.diagrams.summary import ARM_LIMITS, limit_violations
from rtvla.models.mpc.controller import (CODE_FALLBACK_FAILED, CODE_FALLBACK_INFEASIBLE, CODE_PLAN, MpcController,
                                         priority_interval, safe_step)
from rtvla.models.mpc.failure import tick_failure
from rtvla.models.mpc.problem import MpcLimits, MpcProblem, MpcWeights

H = 0.004
CHAIN = ("{speed: {factor: 2.0}, retimer: {method: accel_sqp}, command: {kind: mpc}, "
         "policy: {compensate_delays: true}, duration: 6.0")


def chain(faults: str = "", response: str = "brake"):
    text = CHAIN.replace("command: {kind: mpc}", f"command: {{kind: mpc, on_mpc_failure: {response}}}")
    return load_scenario("latch", text + (f", faults: {{mpc_failure: {faults}}}" if faults else "") + "}")


def test_the_ticks_hit_arrive_at_the_rate_and_do_not_depend_on_the_kind():
    ticks = range(40000)
    hit = np.array([tick_failure(5, k, 0.1, "error") for k in ticks])
    assert np.mean(hit != "") == pytest.approx(0.1, abs=0.006)  # 4 standard errors
    assert set(hit) == {"", "error"}
    mixed = np.array([tick_failure(5, k, 0.1, "mixed") for k in ticks])
    np.testing.assert_array_equal(mixed != "", hit != "")
    assert np.mean(mixed[mixed != ""] == "timeout") == pytest.approx(0.5, abs=0.03)
    assert not any(tick_failure(5, k, 0.0, "timeout") for k in range(1000))


class Spy:
    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def reset(self):
        self.inner.reset()

    def solve(self, P, relax=None, which=None):
        self.calls += 1
        return self.inner.solve(P, relax, which)


@pytest.mark.parametrize("failure, calls", [("error", 0), ("timeout", 1)])
def test_a_failed_solve_gives_every_joint_the_braking_fallback(failure, calls):
    pr = MpcProblem(10, H, 0.15, MpcWeights())
    lim = MpcLimits(lower=[-2.0, -2.0], upper=[2.0, 2.0], velocity=[3.0, 3.0], acceleration=[80.0, 80.0],
                    deviation=[0.45, 0.45])
    ctrl = MpcController(pr, lim)
    spy = ctrl.backend = Spy(ctrl.backend)
    y1, y2 = np.array([0.1, -0.2]), np.array([0.09, -0.2])
    P = pr.params(y1, y1, y2, np.tile([0.5, -1.0], (11, 1)))
    res = ctrl.solve(P, failure=failure)
    assert spy.calls == calls  # an error never reaches the solver; a timeout's answer is discarded
    assert np.all(res.codes == CODE_FALLBACK_FAILED)
    lt = lim.per_tick(H)
    expected = np.clip(safe_step(P[:, 3], y1, y2, lt, y1), *priority_interval(y1, y2, lt))
    np.testing.assert_array_equal(res.command, expected)
    assert np.all(np.abs(res.plan - res.command[:, None]) == 0)
    with pytest.raises(ValueError, match="failure"):
        ctrl.solve(P, failure="crash")


def test_an_episode_with_mpc_failures_falls_back_on_the_ticks_hit_and_keeps_every_limit():
    res = run(chain("{rate: 0.05, kind: mixed}"))
    log, s = res.log, res.summary
    t = log["time"].to_numpy()
    ticks = np.rint(t / H).astype(int)
    # The update at t_k writes the command the servo holds from t_{k+1}: the log row at t_{k+1}
    # shows it. Code 3 exactly on the rows after the ticks hit.
    hit = np.array([k > 0 and tick_failure(res.scenario.seed, k - 1, 0.05, "mixed") != "" for k in ticks])
    code = log["command.code"].to_numpy()
    assert np.all(code[hit] == CODE_FALLBACK_FAILED)
    assert np.all(code[~hit] < CODE_FALLBACK_FAILED)
    assert 0.04 < hit.mean() < 0.06
    n_events = int(np.count_nonzero([tick_failure(res.scenario.seed, k, 0.05, "mixed") for k in range(ticks[-1] + 1)]))
    assert s["n_faults"] == n_events and s["faults"] == f"mpc_failure:{n_events}"
    assert s["limit_violations"] == 0
    assert s["success"] is True or s["outcome"] == "running"


def test_with_the_plan_response_a_failed_tick_sends_the_last_solved_plan():
    brake = run(chain("{rate: 0.2, kind: error}")).summary
    res = run(chain("{rate: 0.2, kind: error}", response="plan"))
    log, s = res.log, res.summary
    ticks = np.rint(log["time"].to_numpy() / H).astype(int)
    hit = np.array([k > 0 and tick_failure(res.scenario.seed, k - 1, 0.2, "error") != "" for k in ticks])
    code = log["command.code"].to_numpy()
    # Each failed tick rides the plan (code 5) -- or brakes once a burst has used up the plan's 15 ticks.
    assert np.all(np.isin(code[hit], [CODE_PLAN, CODE_FALLBACK_FAILED]))
    assert np.mean(code[hit] == CODE_PLAN) > 0.99
    assert np.all(code[~hit] <= CODE_FALLBACK_INFEASIBLE)
    assert s["limit_violations"] == 0 and s["n_faults"] == brake["n_faults"]
    assert s["tracking_rms"] < brake["tracking_rms"]
    with pytest.raises(ScenarioError, match=r"command\.on_mpc_failure"):
        chain(response="coast")


def test_with_the_fault_off_the_episode_is_unchanged():
    base = run(chain())
    off = run(chain("{rate: 0.0, kind: timeout}"))
    pd.testing.assert_frame_equal(base.log, off.log, check_exact=True)
    assert off.summary["n_faults"] == 0 and base.summary["limit_violations"] == 0


def test_bad_fault_fields_are_named():
    with pytest.raises(ScenarioError, match=r"faults\.mpc_failure\.rate"):
        chain("{rate: 1.5}")
    with pytest.raises(ScenarioError, match=r"faults\.mpc_failure\.kind"):
        chain("{rate: 0.1, kind: crash}")


def _log(y):
    y = np.asarray(y, float)
    return pd.DataFrame({"time": np.arange(len(y)) * H} | {f"command.y[{i}]": y[:, i] for i in range(y.shape[1])})


def test_limit_violations_count_the_ticks_that_break_the_arms_limits():
    lim = ARM_LIMITS
    V, A = H * lim.velocity, H * H * lim.acceleration
    mid = np.tile(0.5 * (lim.lower + lim.upper), (60, 1))
    none = {"limit_violations": 0, "limit_violations_position": 0, "limit_violations_velocity": 0,
            "limit_violations_acceleration": 0}
    assert limit_violations(_log(mid), H) == none
    # Joint 0 speeds up at exactly the acceleration limit to exactly the velocity limit: none.
    steps = np.minimum(np.arange(60) * A[0], V[0])
    ramp = mid.copy()
    ramp[:, 0] += np.cumsum(steps) - np.cumsum(steps)[30]
    assert limit_violations(_log(ramp), H) == none
    # ... and one tick of that ramp 1 % faster than the limit: one violation.
    fast = ramp.copy()
    fast[50:, 0] += 0.01 * V[0]
    assert limit_violations(_log(fast), H) == none | {"limit_violations": 1, "limit_violations_velocity": 1}
    # One step change of velocity 1 % above the acceleration limit (then steady, slow): one violation.
    kink = mid.copy()
    kink[:, 2] += np.cumsum(np.where(np.arange(60) >= 20, 1.01 * A[2], 0.0))
    assert limit_violations(_log(kink), H) == none | {"limit_violations": 1, "limit_violations_acceleration": 1}
    # Resting on the upper limit, one tick 1e-6 rad beyond it: one violation (slow and smooth otherwise).
    edge = mid.copy()
    edge[:, 4] = lim.upper[4]
    edge[30, 4] += 1e-6
    assert limit_violations(_log(edge), H) == none | {"limit_violations": 1, "limit_violations_position": 1}
    # Float round-off on a limit is not a violation.
    edge[30, 4] = lim.upper[4] + 1e-12
    assert limit_violations(_log(edge), H) == none
