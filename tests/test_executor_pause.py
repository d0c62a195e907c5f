"""The executor's responses to a missing chunk (the pause) and its online
latency estimate, with property tests of the splice arithmetic."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from rtvla.models.chunk_pause import PauseSettings, brake
from rtvla.models.chunk_plan import splice
from rtvla.models.latency_estimate import LatencyEstimate, estimate, initial_state, record
from rtvla.systems.client.chunk_executor import ChunkExecutor
from rtvla.systems.messages import ActionChunk, InferenceRequest, TimedChunk

Q0 = np.array([0.1, -0.2, 0.3])
PROPERTY = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def test_the_online_estimate_skips_the_cold_start_and_waits_for_enough_round_trips():
    x = initial_state(20)
    record(x, 5.0, 1)  # the first request: a cold start, not counted
    assert x[0] == 0
    for i in range(2, 11):
        record(x, 0.05 + 0.001 * i, i)
    assert estimate(x, 0.9, 0.07) == 0.07  # 9 < 1 / (1 - 0.9)
    record(x, 0.2, 11)
    assert estimate(x, 0.9, 0.07) == pytest.approx(np.quantile(x[1:11], 0.9))
    for i in range(12, 40):  # the window keeps the newest 20
        record(x, 0.1, i)
    assert estimate(x, 0.5, 0.07) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="latency_estimate"):
        LatencyEstimate("oracle")
    with pytest.raises(ValueError, match="pause_after"):
        PauseSettings(-1.0)


@given(rows=st.integers(2, 80), j=st.integers(1, 79), h=st.floats(0.001, 0.01), a=st.floats(1.0, 400.0),
       step=st.lists(st.floats(-0.01, 0.01), min_size=3, max_size=3), curve=st.floats(0.0, 0.5))
@PROPERTY
def test_braking_stays_on_the_path_and_never_steps_beyond_it(rows, j, h, a, step, curve):
    i = np.arange(rows + 20)[:, None]
    q = Q0 + i * np.asarray(step) + curve * np.sin(i / 7.0) * np.abs(step)  # a smooth path, rows + padding
    s = i[:, 0] * 0.02
    last = rows - 1
    j = min(j, last + 1)
    q0, s0 = q.copy(), s.copy()
    new_last = brake(s, q, j, last, h, np.full(3, a))
    np.testing.assert_array_equal(q[:j], q0[:j])  # the rows already executed are untouched
    if j >= last:
        assert new_last == last
        return
    path = q0[j - 1:last + 1]
    largest = np.abs(np.diff(path, axis=0)).max()
    steps = np.abs(np.diff(q[j - 1:new_last + 2], axis=0)).max(axis=1)
    assert steps.max() <= largest + 1e-12  # no jump: never a step beyond the plan's own
    assert np.all(q[new_last:] == q[new_last])  # at rest after the last row
    assert np.all(q[j:new_last + 1] >= path.min(axis=0) - 1e-12) and np.all(q[j:new_last + 1] <= path.max(axis=0) + 1e-12)
    if curve == 0.0 and new_last - j + 1 < 2 * (last - j + 1) + 1:  # a straight path with room to brake
        accel = np.abs(np.diff(q[j - 2 if j >= 2 else 0:new_last + 2], n=2, axis=0)).max() / h ** 2
        assert accel <= a * (1 + 1e-6) + 1e-9


def _timed(t_start, w, dt):
    c = ActionChunk(chunk_id=1, request_id=1, waypoints=w, dt_demo=dt, s_start=0.0, t_start=t_start,
                    t_request=t_start - 0.05, t_answer=t_start)
    return TimedChunk(chunk=c, step_durations=np.full(len(w) - 1, dt), speed_factors=np.ones(len(w) - 1),
                      method="uniform")


@given(h=st.floats(0.001, 0.01), t0=st.floats(0.0, 10.0), last=st.integers(0, 60), ahead=st.integers(0, 70),
       latency=st.floats(-0.3, 0.5), resume=st.booleans(), mode=st.sampled_from(("rtc", "naive", "sync")))
@PROPERTY
def test_a_splice_never_lands_before_the_executed_actions(h, t0, last, ahead, latency, resume, mode):
    rows = 2000  # room for the latest, slowest chunk: the capacity check is not under test
    plan_s = np.arange(rows) * 0.01
    plan_q = Q0 + np.outer(np.arange(rows) * 0.001, np.ones(3))
    plan_q[last + 1:] = plan_q[last]
    t_next = t0 + ahead * h
    j = ahead
    w = plan_q[min(j, last)] + np.outer(np.arange(12) * 0.002, np.ones(3))
    old = plan_q.copy()
    total, rec = splice(plan_s, plan_q, t0, last, t_next, h, rows, mode, 0.0, None,
                        _timed(t_next + round(latency / h) * h, w, 0.02), resume)  # on the grid, as requested
    assert rec["t_splice"] >= t_next - 1e-9  # never at a tick already executed
    k = int(round((rec["t_splice"] - t0) / h))
    kept = np.minimum(np.arange(j, k), last)
    np.testing.assert_array_equal(plan_q[:kept.size], old[kept])  # the prefix still to run is the old plan
    if resume or mode != "rtc":  # from the first waypoint: the step at the splice is that to w[0]
        assert rec["jump"] == pytest.approx(np.abs(w[0] - old[min(k, last)]).max(), abs=1e-12)


class Server:
    """A stand-in server on a straight demonstration path: answers each request
    with the path from its ``s_start`` after a drawn latency, or never (lost)."""

    def __init__(self, velocity, dt, pattern):
        self.v, self.dt, self.pattern = velocity, dt, pattern
        self.due, self.chunk_id = [], 0

    def path(self, s):
        return Q0 + np.outer(s, self.v)

    def see(self, req: InferenceRequest, t):
        i = req.request_id - 2
        # The first answer comes in time: a late one onto the resting start would skip its past
        # (real-time chunking without a pause, the same with or without faults).
        kind, latency = self.pattern[i % len(self.pattern)] if i >= 0 else ("ok", 0.02)
        if kind != "lost":
            s = req.s_start + self.dt * np.arange(25)
            self.due.append((t + latency, req, s))

    def answer(self, t):
        ready = [d for d in self.due if d[0] <= t + 1e-12]
        if not ready:
            return None
        self.due = [d for d in self.due if d[0] > t + 1e-12]
        _, req, s = ready[-1]
        self.chunk_id += 1
        c = ActionChunk(chunk_id=self.chunk_id, request_id=req.request_id, waypoints=self.path(s), dt_demo=self.dt,
                        s_start=req.s_start, t_start=req.t_start, t_request=req.t_request, t_answer=t)
        return TimedChunk(chunk=c, step_durations=np.full(24, self.dt), speed_factors=np.ones(24), method="uniform")


@given(h=st.sampled_from((0.002, 0.004, 0.005, 0.01)), online=st.booleans(),
       pattern=st.lists(st.tuples(st.sampled_from(("ok", "ok", "stall", "lost")), st.floats(0.0, 0.15)),
                        min_size=1, max_size=6))
@PROPERTY
def test_under_faults_the_reference_never_steps_beyond_a_chunk_step(h, online, pattern):
    pattern = [(k, lat + (0.6 if k == "stall" else 0.0)) for k, lat in pattern]
    server = Server(np.array([0.3, -0.2, 0.1]), 0.02, pattern)
    # trigger_remaining 0.3 s > the slowest answer that is not a fault: the plan runs out only in a
    # fault, and then the pause brakes it (a late answer onto a plan that ran out without a pause
    # skips the chunk's past, real-time chunking as the bound analysis models it).
    ex = ChunkExecutor(3, h, 5, 2000, 0.3, 0.03, Q0, pause=PauseSettings(0.2, (50.0, 50.0, 50.0)),
                       latency_estimate=LatencyEstimate("online" if online else "fixed", 0.9, 10))
    sim = Simulator(ex)
    ctx = sim.get_mutable_context()
    ex.GetInputPort("timed_chunk").FixValue(ctx, AbstractValue.Make(None))
    ex.GetInputPort("chunk_id").FixValue(ctx, [0.0])
    sim.Initialize()
    seen, refs = 0, []
    for k in range(int(round(2.5 / h))):
        t = k * h
        sim.AdvanceTo(t)
        req = InferenceRequest.from_vector(ex.GetOutputPort("request").Eval(ctx))
        if req.request_id > seen:
            seen = req.request_id
            server.see(req, t)
        tc = server.answer(t)
        if tc is not None:
            ex.GetInputPort("timed_chunk").FixValue(ctx, AbstractValue.Make(tc))
            ex.GetInputPort("chunk_id").FixValue(ctx, [float(tc.chunk_id)])
        refs.append(ex.GetOutputPort("reference").Eval(ctx)[:3].copy())
    largest = np.abs(server.v).max() * h  # the largest step inside any chunk, resampled
    steps = np.abs(np.diff(np.array(refs), axis=0)).max(axis=1)
    assert steps.max() <= largest * (1 + 1e-9) + 1e-12
    for rec in ex.splice_log(ctx):
        if not rec["rejected"]:
            assert rec["t_splice"] >= rec["t_received"] + h - 1e-9  # never before the executed actions


def test_braking_never_runs_past_the_plan_buffer():
    q = Q0 + np.outer(np.arange(100) * 0.01, np.ones(3))
    s = np.arange(100) * 0.02
    new_last = brake(s, q, 50, 80, 0.004, np.full(3, 1.0), max_last=60)
    assert new_last == 60 and np.all(q[60:] == q[60])
