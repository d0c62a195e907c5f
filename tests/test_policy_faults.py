"""The policy server's faults: heavy-tailed latency, inference stalls, a silent
server and malformed chunks -- injected at their rates, answered as the
README's fault table says, and nothing at all when off."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import ScenarioError, load_scenario
from rtvla.models.demo_path import generate_demo_path
from rtvla.models.inference_latency import InferenceLatency
from rtvla.models.scripted_policy import ScriptedPathPolicy
from rtvla.models.server_faults import MALFORMED_KINDS, ServerFaults, malformed_kind, stall_duration
from rtvla.systems.messages import RequestLayout
from rtvla.systems.server.async_policy import AsyncPolicy

H = 0.004
Q0 = np.array([0.0, 0.5, -0.5])


def test_lognormal_latency_is_a_pure_draw_with_the_asked_mean_and_spread():
    lat = InferenceLatency("lognormal", 0.06, 0.04, minimum=0.01)
    draws = np.array([lat.draw(3, i) for i in range(20000)])
    assert lat.draw(3, 17) == draws[17] and lat.draw(4, 17) != draws[17]
    assert draws.mean() == pytest.approx(0.06, rel=0.03)
    assert draws.std() == pytest.approx(0.04, rel=0.1)
    assert draws.min() >= 0.01
    assert np.mean(draws > 0.06 + 4 * 0.04) > 0  # a heavy tail: beyond the normal kind's clip
    assert lat.worst() > np.quantile(draws, 0.999)


def test_latency_and_fault_fields_are_checked_by_name():
    with pytest.raises(ScenarioError, match="policy.latency.mean"):
        load_scenario("default", "{policy: {latency: {kind: lognormal, mean: 0.0}}}")
    with pytest.raises(ScenarioError, match="faults.inference_stall.rate"):
        load_scenario("default", "{faults: {inference_stall: {rate: 1.5}}}")
    with pytest.raises(ScenarioError, match="faults.server_silence.duration"):
        load_scenario("default", "{faults: {server_silence: {rate: 0.1, duration: [2.0, 1.0]}}}")
    with pytest.raises(ScenarioError, match="faults.malformed_chunk.kinds"):
        load_scenario("default", "{faults: {malformed_chunk: {rate: 0.1, kinds: [nan, upside_down]}}}")
    with pytest.raises(ScenarioError, match="executor.latency_estimate"):
        load_scenario("default", "{executor: {latency_estimate: psychic}}")
    with pytest.raises(ScenarioError, match="executor.latency_quantile"):
        load_scenario("default", "{executor: {latency_quantile: 1.5}}")
    with pytest.raises(ScenarioError, match="executor.pause_after"):
        load_scenario("default", "{executor: {pause_after: -0.2}}")


def test_stalls_and_malformed_answers_strike_at_their_rates():
    stalls = np.array([stall_duration(5, i, 0.1, (0.5, 2.0)) for i in range(4000)])
    assert np.mean(stalls > 0) == pytest.approx(0.1, abs=0.015)
    assert stalls[stalls > 0].min() >= 0.5 and stalls.max() <= 2.0
    kinds = [malformed_kind(5, i, 0.2, MALFORMED_KINDS) for i in range(4000)]
    hit = [k for k in kinds if k]
    assert len(hit) / 4000 == pytest.approx(0.2, abs=0.02)
    for k in MALFORMED_KINDS:  # drawn uniformly
        assert hit.count(k) / len(hit) == pytest.approx(0.25, abs=0.05)
    assert not any(stall_duration(5, i, 0.0, (0.5, 2.0)) for i in range(100))
    assert not any(malformed_kind(5, i, 0.0, MALFORMED_KINDS) for i in range(100))


def _server(faults, latency=0.048):
    path = generate_demo_path(3, Q0, duration=5.0)
    pol = AsyncPolicy(ScriptedPathPolicy(path, 8, 0.025), H, InferenceLatency("constant", latency), seed=7,
                      faults=faults)
    sim = Simulator(pol)
    c = sim.get_mutable_context()
    pol.GetInputPort("frame").FixValue(c, AbstractValue.Make(None))
    pol.GetInputPort("joint_reading").FixValue(c, np.concatenate([[0.0], Q0]))
    return pol, sim, c


def _ask(pol, c, rid, t):
    v = np.zeros(RequestLayout.size(3))
    v[:4] = [rid, t, t + 0.07, 0.0]
    v[4:] = Q0
    pol.GetInputPort("request").FixValue(c, v)


def test_a_stalled_request_is_answered_late_by_its_stall_and_recorded():
    rid = next(i for i in range(1, 200) if stall_duration(7, i, 0.3, (0.5, 2.0)) > 0)
    stall = stall_duration(7, rid, 0.3, (0.5, 2.0))
    pol, sim, c = _server(ServerFaults(stall_rate=0.3))
    _ask(pol, c, rid, 0.0)
    sim.AdvanceTo(0.048 + stall - 0.01)
    assert pol.GetOutputPort("chunk").Eval(c) is None
    sim.AdvanceTo(0.048 + stall + 0.01)
    assert pol.GetOutputPort("chunk").Eval(c).request_id == rid
    (event,) = pol.fault_events(c)
    assert event.name == "inference_stall" and event.t_end - event.t_start == pytest.approx(0.048 + stall)


def test_a_silent_server_loses_requests_and_a_running_inference_then_comes_back():
    pol, sim, c = _server(ServerFaults(silence=((0.02, 0.3),)), latency=0.05)
    _ask(pol, c, 1, 0.0)  # seen at 0.004, due at 0.054: the silence at 0.02 loses it
    sim.AdvanceTo(0.1)
    _ask(pol, c, 2, 0.1)  # in the window: lost
    sim.AdvanceTo(0.35)
    assert pol.GetOutputPort("chunk").Eval(c) is None
    assert [f["request_id"] for f in pol.failures] == [1, 2] and all(f["kind"] == "lost" for f in pol.failures)
    _ask(pol, c, 3, 0.35)  # back: answered
    sim.AdvanceTo(0.45)
    assert pol.GetOutputPort("chunk").Eval(c).request_id == 3
    (event,) = pol.fault_events(c)
    assert (event.name, event.t_start, event.t_end) == ("server_silence", 0.02, 0.3)


def _episode(over, name="default", duration=4.0):
    s = load_scenario(name, over)
    s.duration = duration
    return run(s)


def test_every_malformed_answer_is_rejected_with_its_reason_and_the_plan_runs_on():
    r = _episode("{executor: {deadline: 3.0}, faults: {malformed_chunk: {rate: 0.4}}}", duration=8.0)
    chunks = r.chunks[r.chunks["step"] == 0]
    events = [e for e in r.summary["faults"].split("; ")]
    assert events and events[0].startswith("malformed_chunk:")
    kinds = {int(rid): malformed_kind(r.scenario.seed, int(rid), 0.4, MALFORMED_KINDS)
             for rid in chunks["request_id"]}
    words = {"nan": "not a finite position", "shape": "wrong shape", "limits": "outside the joint range",
             "time": "time going backwards"}
    assert len({k for k in kinds.values() if k}) >= 3  # (each kind alone: tests/test_chunk_validator.py)
    for _, row in chunks.iterrows():
        kind = kinds[int(row["request_id"])]
        if kind:
            assert words[kind] in row["rejected"], (kind, row["rejected"])
        elif "superseded" not in row["rejected"]:
            assert row["rejected"] == ""
    # The plan is never touched by garbage: the reference stays inside the joint range and jumps nowhere.
    assert r.summary["splice_jump_ratio"] <= 1.0 + 1e-9
    assert int(r.summary["faults"].split(":")[1]) == sum(1 for k in kinds.values() if k)


def test_off_by_default_nothing_is_injected_nor_paused():
    s = load_scenario("default")
    for f in ("inference_stall", "server_silence", "malformed_chunk"):
        assert getattr(s.faults, f).rate == 0.0
    assert s.executor.latency_estimate == "fixed"
    r = _episode("{}", duration=3.0)
    assert r.summary["n_faults"] == 0 and r.summary["n_pauses"] == 0 and r.summary["n_rejected_chunks"] == 0


def test_a_silence_is_ridden_out_by_a_pause_without_a_jump():
    r = _episode("{speed: {factor: 2.0}, executor: {deadline: 3.0}, "
                 "faults: {server_silence: {rate: 0.5, duration: [0.4, 0.8]}}}", duration=6.0)
    assert r.summary["faults"].startswith("server_silence:") and r.summary["n_pauses"] >= 1
    assert r.summary["policy_timeout"] in (0, False)
    assert r.summary["splice_step_max"] <= r.summary["chunk_step_max"] + 1e-12
    paused = r.log["executor.paused"].to_numpy() > 0.5
    ref = r.log[[c for c in r.log.columns if c.startswith("executor.reference[")][:6]].to_numpy()
    step = np.abs(np.diff(ref, axis=0)).max(axis=1)
    assert step[paused[1:]].max() <= r.summary["chunk_step_max"] + 1e-12  # braking: no step beyond a chunk's
    assert np.any(step[paused[1:]] == 0)  # and at rest while the server is silent


def test_a_silence_beyond_the_deadline_fails_the_task_naming_the_fault():
    s = load_scenario("latch", "{speed: {factor: 2.0}, faults: {server_silence: {rate: 0.2, duration: [3.0, 3.0]}}}")
    r = run(s)
    assert not r.summary["success"]
    assert r.summary["failure_cause"] == "policy timeout"
    assert "server_silence" in r.summary["failure_faults"]
