"""AsyncPolicy with the scripted chunk model: request -> think -> answer."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from rtvla.models.demo_path import generate_demo_path
from rtvla.models.inference_latency import InferenceLatency
from rtvla.models.scripted_policy import ScriptedPathPolicy
from rtvla.systems.messages import ActionChunk, Frame, RequestLayout
from rtvla.systems.server.async_policy import AsyncPolicy

H = 0.004
Q0 = np.array([0.0, 0.5, -0.5])


def make(latency=InferenceLatency("constant", 0.048), horizon=8):
    path = generate_demo_path(3, Q0, duration=5.0)
    return AsyncPolicy(ScriptedPathPolicy(path, horizon, 0.025), H, latency, seed=7), path


def request(rid, t_req, t_start, s_start, q_start):
    v = np.zeros(RequestLayout.size(3))
    v[:4] = [rid, t_req, t_start, s_start]
    v[4:] = q_start
    return v


def test_ports():
    pol, _ = make()
    assert pol.GetInputPort("joint_reading").size() == 4
    assert pol.GetInputPort("request").size() == 7
    assert pol.GetOutputPort("status").size() == len(AsyncPolicy.STATUS_FIELDS)
    assert not pol.HasAnyDirectFeedthrough()
    c = pol.CreateDefaultContext()
    assert pol.GetOutputPort("chunk").Eval(c) is None


def test_answers_after_its_latency_with_the_demonstration_from_s_start():
    pol, path = make()
    sim = Simulator(pol)
    c = sim.get_mutable_context()
    frame = Frame(index=3, t_exposure=0.0, stamp=0.055, t_available=0.088, content=Q0)
    pol.GetInputPort("frame").FixValue(c, AbstractValue.Make(frame))
    pol.GetInputPort("joint_reading").FixValue(c, np.concatenate([[0.096], Q0]))
    pol.GetInputPort("request").FixValue(c, request(0, 0, 0, 0, Q0))
    sim.AdvanceTo(0.1)
    pol.GetInputPort("request").FixValue(c, request(1, 0.1, 0.17, 1.3, Q0))
    sim.AdvanceTo(0.1 + H / 2)  # seen at the tick 0.1
    status = dict(zip(AsyncPolicy.STATUS_FIELDS, pol.GetOutputPort("status").Eval(c)))
    assert status["busy"] == 1 and status["n_inferences"] == 1
    assert status["t_answer_pending"] == pytest.approx(0.148)
    sim.AdvanceTo(0.148)  # not yet: published by the update at the tick 0.148
    assert pol.GetOutputPort("chunk").Eval(c) is None
    sim.AdvanceTo(0.148 + H / 2)
    chunk = pol.GetOutputPort("chunk").Eval(c)
    assert isinstance(chunk, ActionChunk)
    assert chunk.chunk_id == 1 and chunk.request_id == 1
    assert chunk.t_start == 0.17 and chunk.t_request == 0.1 and chunk.t_answer == pytest.approx(0.148)
    assert chunk.frame_index == 3 and chunk.frame_stamp == 0.055 and chunk.reading_stamp == 0.096
    # The demonstration from s_start on, starting exactly at the prefix end q_start.
    np.testing.assert_allclose(chunk.waypoints[1:], path(1.3 + 0.025 * np.arange(8))[1:])
    np.testing.assert_array_equal(chunk.waypoints[0], Q0)
    assert chunk.s_start == 1.3 and chunk.dt_demo == 0.025


def test_latency_draws_are_seeded_and_within_their_distribution():
    lat = InferenceLatency("uniform", 0.05, 0.01)
    a = [lat.draw(1, i) for i in range(200)]
    assert a == [lat.draw(1, i) for i in range(200)]
    assert a != [lat.draw(2, i) for i in range(200)]
    assert min(a) >= 0.04 and max(a) <= 0.06
    n = InferenceLatency("normal", 0.05, 0.02, minimum=0.03)
    b = [n.draw(0, i) for i in range(500)]
    assert min(b) >= 0.03 and max(b) <= 0.05 + 4 * 0.02
    with pytest.raises(ValueError, match="kind"):
        InferenceLatency("gamma")
    with pytest.raises(ValueError, match="mean"):
        InferenceLatency("constant", -0.01)


def test_a_model_that_returns_the_wrong_shape_is_named():
    class Bad:
        horizon, dt_demo, num_joints = 4, 0.02, 3

        def make_chunk(self, **kw):
            return np.zeros((3, 3))

    pol = AsyncPolicy(Bad(), H, InferenceLatency())
    sim = Simulator(pol)
    c = sim.get_mutable_context()
    pol.GetInputPort("frame").FixValue(c, AbstractValue.Make(None))
    pol.GetInputPort("joint_reading").FixValue(c, np.zeros(4))
    pol.GetInputPort("request").FixValue(c, request(1, 0, 0.05, 0, Q0))
    with pytest.raises(Exception, match=r"shape \(3, 3\), expected \(H, n\) = \(4, 3\)"):
        sim.AdvanceTo(0.01)


def test_scripted_model_validates_its_arguments():
    path = generate_demo_path(0, Q0, 2.0)
    with pytest.raises(ValueError, match="horizon"):
        ScriptedPathPolicy(path, 1, 0.02)
    with pytest.raises(ValueError, match="dt_demo"):
        ScriptedPathPolicy(path, 10, 0.0)
