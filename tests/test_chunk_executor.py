"""ChunkExecutor alone: ports, splicing at the predicted tick, triggering,
padding, and rejecting bad chunks without disturbing the running plan."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from rtvla.systems.client.chunk_executor import ChunkExecutor, InvalidChunkError
from rtvla.systems.messages import ActionChunk, InferenceRequest, TimedChunk

H_SERVO = 0.004
N = 5
Q0 = np.array([0.1, -0.2, 0.3])


def make_executor(**kw):
    args = dict(num_joints=3, period=H_SERVO, horizon=N, capacity=200, trigger_remaining=0.1,
                predicted_latency=0.03, initial_q=Q0)
    args.update(kw)
    return ChunkExecutor(**args)


def make_chunk(chunk_id, t_start, waypoints, dt=0.02, request_id=None, s_start=0.0):
    w = np.asarray(waypoints, dtype=float)
    c = ActionChunk(chunk_id=chunk_id, request_id=chunk_id if request_id is None else request_id,
                    waypoints=w, dt_demo=dt, s_start=s_start, t_start=t_start, t_request=0.0, t_answer=0.0)
    return TimedChunk(chunk=c, step_durations=np.full(w.shape[0] - 1, dt),
                      speed_factors=np.ones(w.shape[0] - 1), method="uniform")


class Harness:
    def __init__(self, ex):
        self.ex = ex
        self.sim = Simulator(ex)
        self.ctx = self.sim.get_mutable_context()
        self.set_chunk(None, 0)
        self.sim.Initialize()

    def set_chunk(self, tc, chunk_id):
        self.ex.GetInputPort("timed_chunk").FixValue(self.ctx, AbstractValue.Make(tc))
        self.ex.GetInputPort("chunk_id").FixValue(self.ctx, [float(chunk_id)])

    def at(self, t):
        self.sim.AdvanceTo(t)
        return self

    def reference(self):
        return self.ex.GetOutputPort("reference").Eval(self.ctx).reshape(N + 1, 3)

    def status(self):
        v = self.ex.GetOutputPort("status").Eval(self.ctx)
        return dict(zip(ChunkExecutor.STATUS_FIELDS, v))

    def request(self):
        return InferenceRequest.from_vector(self.ex.GetOutputPort("request").Eval(self.ctx))


def test_ports_sizes_and_no_feedthrough():
    ex = make_executor()
    assert ex.GetOutputPort("reference").size() == (N + 1) * 3
    assert ex.GetOutputPort("request").size() == 4 + 3
    assert ex.GetOutputPort("status").size() == len(ChunkExecutor.STATUS_FIELDS) + 3
    assert ex.GetInputPort("chunk_id").size() == 1
    assert not ex.HasAnyDirectFeedthrough()
    c = ex.CreateDefaultContext()
    np.testing.assert_array_equal(ex.GetOutputPort("reference").Eval(c), np.tile(Q0, N + 1))


def test_first_tick_requests_a_chunk_starting_after_the_predicted_latency():
    h = Harness(make_executor())
    h.at(H_SERVO / 2)  # the update at t = 0 has run
    r = h.request()
    assert r.request_id == 1 and r.t_request == 0.0
    assert r.t_start == pytest.approx(math.ceil(0.03 / H_SERVO - 1e-9) * H_SERVO)
    assert r.s_start == 0.0
    np.testing.assert_array_equal(r.q_start, Q0)
    # Only one request is outstanding at a time.
    h.at(0.02)
    assert h.request().request_id == 1


def test_splices_at_the_predicted_tick_and_pads_the_horizon():
    h = Harness(make_executor())
    h.at(0.01)
    t_start = h.request().t_start  # 0.032
    w = np.array([Q0, Q0 + 0.02, Q0 + 0.04])
    h.set_chunk(make_chunk(1, t_start, w), 1)
    h.at(0.02)
    st = h.status()
    assert st["active_chunk_id"] == 1 and st["n_splices"] == 1 and st["last_splice_late"] == 0.0
    assert st["last_splice_jump"] == pytest.approx(0.0, abs=1e-12)
    # Sampled exactly at t_start the reference is waypoint 0; 5 ticks (20 ms) later, waypoint 1.
    h.at(t_start)
    ref = h.reference()
    np.testing.assert_allclose(ref[0], w[0], atol=1e-12)
    np.testing.assert_allclose(ref[5], w[1], atol=1e-12)
    np.testing.assert_allclose(ref[2], w[0] + 0.4 * (w[1] - w[0]), atol=1e-12)
    # Past the end, the horizon holds the last waypoint exactly.
    h.at(t_start + 0.036)
    ref = h.reference()
    np.testing.assert_allclose(ref[-1], w[-1], atol=1e-12)
    h.at(t_start + 0.2)
    np.testing.assert_allclose(h.reference(), np.tile(w[-1], (N + 1, 1)), atol=1e-12)
    assert h.status()["holding"] == 1.0


def test_a_late_chunk_starts_at_the_next_tick_and_skips_the_past():
    h = Harness(make_executor())
    h.at(0.1)
    w = np.array([Q0, Q0 + 0.1, Q0 + 0.2])
    h.set_chunk(make_chunk(1, 0.04, w), 1)  # predicted start long past
    h.at(0.1 + H_SERVO / 2)  # the update at 0.1 spliced it for the tick at 0.104
    st = h.status()
    assert st["last_splice_late"] == pytest.approx(0.104 - 0.04, abs=1e-9)
    h.at(0.104)
    np.testing.assert_allclose(h.reference()[0], w[-1], atol=1e-12)  # 0.104 is past the chunk's end (0.08)


def test_requests_when_the_plan_runs_low_with_the_prefix_end():
    h = Harness(make_executor(trigger_remaining=0.1))
    h.at(0.01)
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 10 steps of 20 ms: 0.2 s
    h.set_chunk(make_chunk(1, 0.032, w, s_start=0.0), 1)
    h.at(0.0322)
    assert h.request().request_id == 1
    # Plan ends at 0.232; the request goes out once at most 0.1 s is left.
    h.at(0.2)
    r = h.request()
    assert r.request_id == 2
    assert 0.232 - r.t_request <= 0.1 + H_SERVO + 1e-9
    assert r.t_request > 0.232 - 0.1 - 2 * H_SERVO
    # It says where the plan will be when the new chunk starts.
    assert r.t_start == pytest.approx(r.t_request + 0.03, abs=H_SERVO)
    frac = (r.t_start - 0.032) / 0.02
    np.testing.assert_allclose(r.q_start, Q0 + 0.01 * frac, atol=1e-9)
    assert r.s_start == pytest.approx(0.02 * frac, abs=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_waypoint_is_rejected_and_the_plan_is_not_disturbed(bad):
    def run(inject):
        h = Harness(make_executor())
        h.at(0.01)
        w = np.array([Q0, Q0 + 0.05, Q0 + 0.1, Q0 + 0.15])
        h.set_chunk(make_chunk(1, 0.032, w), 1)
        h.at(0.05)
        if inject:
            w2 = np.array([Q0, Q0, Q0])
            w2[1, 2] = bad
            h.set_chunk(make_chunk(2, 0.06, w2, request_id=1), 2)
        refs = []
        for k in range(20):
            h.at(0.05 + 0.004 * (k + 1))
            refs.append(h.reference().copy())
        return h, np.array(refs)

    clean_h, clean = run(False)
    bad_h, refs = run(True)
    np.testing.assert_array_equal(refs, clean)
    st = bad_h.status()
    assert st["n_rejected"] == 1 and st["active_chunk_id"] == 1
    log = bad_h.ex.splice_log(bad_h.ctx)
    assert log[-1]["chunk_id"] == 2
    assert f"waypoints[1, 2] is {bad!r}, not a finite position" in log[-1]["rejected"]  # nan, inf: plain


def test_raise_mode_stops_with_a_clear_error():
    h = Harness(make_executor(on_invalid_chunk="raise"))
    w = np.array([Q0, Q0, Q0])
    w[2, 0] = np.nan
    h.set_chunk(make_chunk(1, 0.03, w), 1)
    with pytest.raises(Exception, match=r"waypoints\[2, 0\]"):
        h.at(0.02)


def test_wrong_shape_and_bad_durations_are_rejected():
    ex = make_executor()
    with pytest.raises(InvalidChunkError, match="waypoints must be"):
        ex.validate(make_chunk(1, 0.0, np.zeros((3, 4))))
    tc = make_chunk(1, 0.0, np.zeros((3, 3)))
    bad = TimedChunk(chunk=tc.chunk, step_durations=np.array([0.02, 0.0]), speed_factors=np.ones(2), method="x")
    with pytest.raises(InvalidChunkError, match=r"step_durations\[1\]"):
        ex.validate(bad)


def test_a_chunk_too_long_for_the_buffer_is_rejected():
    h = Harness(make_executor(capacity=10))
    h.set_chunk(make_chunk(1, 0.032, np.tile(Q0, (5, 1))), 1)  # 4 x 20 ms = 20 ticks
    h.at(0.01)
    assert "capacity" in h.ex.splice_log(h.ctx)[-1]["rejected"]


def test_bad_construction_arguments_name_the_field():
    with pytest.raises(ValueError, match="horizon"):
        make_executor(horizon=0)
    with pytest.raises(ValueError, match="initial_q"):
        make_executor(initial_q=[0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="on_invalid_chunk"):
        make_executor(on_invalid_chunk="ignore")


@pytest.mark.parametrize("trigger", [0.0, 0.05, 0.1, 0.1 + 1e-12, 0.5])
def test_the_request_goes_out_at_the_first_tick_with_little_enough_plan_left(trigger):
    """The request tick is worked out once per chunk; it must be exactly the
    first tick at which the reported plan_remaining <= trigger_remaining (and
    nothing is outstanding), never a tick early or late."""
    h = Harness(make_executor(trigger_remaining=trigger))
    h.at(H_SERVO / 2)
    assert h.request().request_id == 1  # the one-sample rest plan has run out at once
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 0.2 s of plan
    h.set_chunk(make_chunk(1, h.request().t_start, w), 1)
    seen = []
    for k in range(1, 80):
        h.at(k * H_SERVO + H_SERVO / 2)  # just after the update at tick k
        st = h.status()
        seen.append((st["plan_remaining"], h.request().request_id, h.request().t_request))
    assert h.status()["n_splices"] == 1  # spliced at tick 1, so every row above is the new plan
    first = next(i for i, (rem, _, _) in enumerate(seen) if rem <= trigger + 1e-9)
    rids = [rid for _, rid, _ in seen]
    assert rids[first] == 2 and all(r == 1 for r in rids[:first])
    assert seen[first][2] == pytest.approx((first + 1) * H_SERVO, abs=1e-12)


def test_after_a_rejected_chunk_the_next_request_goes_out_from_the_running_plan():
    h = Harness(make_executor(trigger_remaining=0.05))
    h.at(0.01)
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 0.2 s, from 0.032
    h.set_chunk(make_chunk(1, 0.032, w), 1)
    h.at(0.2)
    assert h.request().request_id == 2  # outstanding
    bad = w.copy()
    bad[3, 1] = np.nan
    h.set_chunk(make_chunk(2, 0.3, bad, request_id=2), 2)
    h.at(0.2 + H_SERVO)  # rejected at the tick it is seen; the plan left is below the trigger
    st = h.status()
    assert st["n_rejected"] == 1 and st["active_chunk_id"] == 1
    assert h.request().request_id == 3 and h.request().t_request == pytest.approx(0.2, abs=H_SERVO)


def test_execute_demo_requests_once_that_much_of_the_new_chunk_has_run():
    # 20 steps of 20 ms (0.4 s of plan); execute_demo 0.1 s: the next request
    # goes out when the plan has run 0.1 s of the chunk's demonstration time,
    # long before only trigger_remaining (0.1 s) is left.
    h = Harness(make_executor(trigger_remaining=0.1, execute_demo=0.1))
    h.at(0.01)
    w = Q0 + np.outer(np.arange(21) * 0.001, np.ones(3))
    h.set_chunk(make_chunk(1, 0.032, w, s_start=0.5), 1)
    h.at(0.12)
    assert h.request().request_id == 1
    h.at(0.14)
    r = h.request()
    assert r.request_id == 2
    assert r.t_request == pytest.approx(0.032 + 0.1 - 0.004, abs=1e-9)  # the update before the tick at s = 0.6
    with pytest.raises(ValueError, match="execute_demo"):
        make_executor(execute_demo=-1.0)


# ------------------------------------------------------------------ modes
@pytest.mark.parametrize("period", [0.002, 0.004, 0.005, 1.0 / 300.0, 0.01])
@pytest.mark.parametrize("latency", [0.0, 0.012, 0.03, 0.05, 0.0501])
def test_rtc_splice_index_from_the_predicted_latency_at_several_rates(period, latency):
    """The predicted start is the first servo tick at or after t_request +
    predicted_latency (seconds converted on the actual grid, never a tick
    early or late), and the chunk's waypoint 0 is the reference exactly at
    that tick, the old plan still running at the tick before it."""
    ex = make_executor(period=period, predicted_latency=latency)
    h = Harness(ex)
    h.at(period / 2)  # the update at t = 0 asked
    r = h.request()
    k = r.t_start / period
    assert abs(k - round(k)) < 1e-9  # on the grid
    assert r.t_start >= latency - 1e-12 and r.t_start - period < latency - 1e-12
    if r.t_start < period:
        return  # zero latency: the start is the request's own tick, already past
    w = np.array([Q0 + 0.05, Q0 + 0.06, Q0 + 0.07])
    h.set_chunk(make_chunk(1, r.t_start, w), 1)
    # Between ticks t_{k-1} and t_k the output holds the reference for t_k
    # (written by the update at t_{k-1}); sample mid-interval, clear of rounding.
    if round(k) >= 2:
        h.at(r.t_start - 1.5 * period)
        np.testing.assert_allclose(h.reference()[0], Q0, atol=1e-12)  # the rest plan until then
    h.at(r.t_start - 0.5 * period)
    assert h.status()["n_splices"] == 1
    np.testing.assert_allclose(h.reference()[0], w[0], atol=1e-12)


def test_naive_mode_asks_from_where_the_plan_is_and_starts_the_chunk_on_arrival():
    h = Harness(make_executor(mode="naive", trigger_remaining=0.1))
    h.at(0.01)
    r = h.request()
    assert r.t_start == pytest.approx(H_SERVO) and r.t_request == 0.0  # no prefix: the tick after the request
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 0.2 s of plan
    h.set_chunk(make_chunk(1, r.t_start, w), 1)  # seen by the update at 0.012, for the tick at 0.016
    h.at(0.016)
    np.testing.assert_allclose(h.reference()[0], w[0], atol=1e-12)  # from waypoint 0, not skipped
    assert h.status()["last_splice_late"] == 0.0
    # The second request carries the plan at the tick after it; its chunk,
    # arriving later, restarts from that point: a jump back by what ran meanwhile.
    h.at(0.13)
    r2 = h.request()
    assert r2.request_id == 2
    j = round((r2.t_start - 0.016) / H_SERVO)
    np.testing.assert_allclose(r2.q_start, w[0] + (w[1] - w[0]) * j * H_SERVO / 0.02, atol=1e-12)
    w2 = r2.q_start + np.outer(np.arange(11) * 0.01, np.ones(3))
    h.set_chunk(make_chunk(2, r2.t_start, w2, request_id=2), 2)
    h.at(0.134)  # the update at 0.132 saw it and spliced it for the tick at 0.136
    np.testing.assert_allclose(h.reference()[0], w2[0], atol=1e-12)
    # The old plan (0.5 rad/s) had moved on from q_start by what ran since t_start.
    assert h.status()["last_splice_jump"] == pytest.approx(0.5 * (0.136 - r2.t_start), abs=1e-9)
    assert 0.136 - r2.t_start > 0.01


def test_sync_mode_waits_for_the_plan_to_run_out_and_holds_while_the_policy_thinks():
    h = Harness(make_executor(mode="sync", trigger_remaining=0.1))
    h.at(0.01)
    assert h.request().request_id == 1  # the rest plan has run out at once
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 0.2 s
    h.set_chunk(make_chunk(1, 0.0, w), 1)
    h.at(0.016)
    np.testing.assert_allclose(h.reference()[0], w[0], atol=1e-12)
    h.at(0.2)
    assert h.request().request_id == 1  # trigger_remaining does not apply: the plan has not run out
    h.at(0.016 + 0.2 + H_SERVO / 2)  # the update at the plan's last tick
    st = h.status()
    assert h.request().request_id == 2 and st["holding"] == 1.0
    np.testing.assert_allclose(h.request().q_start, w[-1], atol=1e-12)
    h.at(0.3)  # still thinking: the arm holds the end
    np.testing.assert_allclose(h.reference(), np.tile(w[-1], (N + 1, 1)), atol=1e-12)


def test_sync_mode_executes_only_the_execution_horizon_of_each_chunk():
    h = Harness(make_executor(mode="sync", execute_demo=0.05))
    h.at(0.01)
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 0.2 s; 0.05 s of it = 2.5 steps
    h.set_chunk(make_chunk(1, 0.0, w, s_start=1.0), 1)
    h.at(0.016 + 0.05 + H_SERVO / 2)
    st = h.status()
    assert st["holding"] == 1.0 and st["s"] == pytest.approx(1.05, abs=1e-12)
    np.testing.assert_allclose(h.reference()[0], w[0] + 2.5 * (w[1] - w[0]), atol=1e-12)
    assert h.request().request_id == 2


def test_a_policy_that_misses_its_deadline_leaves_the_arm_holding_the_plan_end():
    h = Harness(make_executor(deadline=0.1, trigger_remaining=0.1))
    h.at(0.01)
    w = Q0 + np.outer(np.arange(11) * 0.01, np.ones(3))  # 0.2 s from 0.032
    h.set_chunk(make_chunk(1, 0.032, w), 1)
    h.at(0.2)
    r = h.request()
    assert r.request_id == 2 and h.status()["policy_timeout"] == 0.0
    t_timeout = r.t_request + 0.1
    h.at(t_timeout - H_SERVO / 2)
    assert h.status()["policy_timeout"] == 0.0  # not a tick early
    h.at(t_timeout + H_SERVO / 2)
    assert h.status()["policy_timeout"] == 1.0
    h.at(0.5)
    np.testing.assert_allclose(h.reference(), np.tile(w[-1], (N + 1, 1)), atol=1e-12)  # finished, holding
    assert h.request().request_id == 2  # no new request
    h.set_chunk(make_chunk(2, 0.6, w + 0.1, request_id=2), 2)  # the answer comes too late
    h.at(0.52)
    st = h.status()
    assert st["n_rejected"] == 1 and st["active_chunk_id"] == 1
    log = h.ex.splice_log(h.ctx)
    assert "deadline" in log[-1]["rejected"]
    np.testing.assert_allclose(h.reference(), np.tile(w[-1], (N + 1, 1)), atol=1e-12)


def test_an_answer_in_time_clears_the_deadline():
    h = Harness(make_executor(deadline=0.05, predicted_latency=0.03))
    h.at(0.01)
    w = Q0 + np.outer(np.arange(21) * 0.001, np.ones(3))  # 0.4 s
    h.set_chunk(make_chunk(1, 0.032, w), 1)
    h.at(0.2)
    st = h.status()
    assert st["n_splices"] == 1 and st["request_id"] == 1 and st["policy_timeout"] == 0.0


def test_chunks_are_clipped_into_the_position_limits():
    lo, hi = Q0 - 0.05, Q0 + 0.05
    h = Harness(make_executor(position_limits=(lo, hi)))
    h.at(0.01)
    w = np.array([Q0, Q0 + 0.04, Q0 + 0.08])  # 0.03 rad beyond: within LIMIT_TOLERANCE, clipped
    h.set_chunk(make_chunk(1, 0.032, w), 1)
    h.at(0.5)
    np.testing.assert_allclose(h.reference()[0], hi, atol=1e-12)
    assert h.ex.splice_log(h.ctx)[0]["n_clipped"] > 0
    with pytest.raises(ValueError, match="position_limits"):
        make_executor(position_limits=(hi, lo))


def test_bad_mode_and_deadline_are_named():
    with pytest.raises(ValueError, match="mode"):
        make_executor(mode="fast")
    with pytest.raises(ValueError, match="deadline"):
        make_executor(deadline=0.0)
