"""SpeedAdapter, TemporalRetimer and the baseline command stage, each alone."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from _stage_diagram import stage_diagram

from rtvla.models.retiming import uniform_squeeze
from rtvla.systems.messages import ActionChunk, SpeedProfile, TimedChunk
from rtvla.systems.client.reference_command import add_reference_command
from rtvla.systems.server.speed_adapter import SpeedAdapter
from rtvla.systems.server.temporal_retimer import TemporalRetimer


def chunk(H=6, n=2, cid=4):
    w = np.cumsum(np.ones((H, n)) * 0.01, axis=0)
    return ActionChunk(chunk_id=cid, request_id=3, waypoints=w, dt_demo=0.025, s_start=1.0,
                       t_start=2.0, t_request=1.9, t_answer=1.95)


def test_speed_adapter_constant_factor():
    a = SpeedAdapter(2.5)
    c = a.CreateDefaultContext()
    a.GetInputPort("chunk").FixValue(c, AbstractValue.Make(None))
    assert a.GetOutputPort("speed_factors").Eval(c) is None
    a.GetInputPort("chunk").FixValue(c, AbstractValue.Make(chunk()))
    p = a.GetOutputPort("speed_factors").Eval(c)
    assert isinstance(p, SpeedProfile) and p.chunk_id == 4
    np.testing.assert_array_equal(p.factors, np.full(5, 2.5))
    assert a.HasDirectFeedthrough(0, 0)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="factor"):
            SpeedAdapter(bad)


def test_speed_adapter_schedule_takes_the_factor_at_each_step_midpoint():
    # chunk(): s_start 1.0, dt_demo 0.025, 5 steps with midpoints 1.0125 .. 1.1125.
    a = SpeedAdapter(1.5, schedule=([1.05, 1.1], [3.0, 2.0]))
    c = a.CreateDefaultContext()
    a.GetInputPort("chunk").FixValue(c, AbstractValue.Make(chunk()))
    np.testing.assert_array_equal(a.GetOutputPort("speed_factors").Eval(c).factors,
                                  [3.0, 3.0, 2.0, 2.0, 1.5])  # past the last end: the constant factor
    for bad, word in ((([1.0, 1.0], [2.0, 2.0]), "increasing"), (([1.0], [0.0]), "factors"),
                      (([1.0, 2.0], [2.0]), "equal length")):
        with pytest.raises(ValueError, match=word):
            SpeedAdapter(1.0, schedule=bad)


def test_task_speed_schedule_speeds_up_transit_phases_only():
    from rtvla.models.tasks import get_task

    task = get_task("pick_and_latch")
    ends, factors = task.speed_schedule(transit=3.0, other=1.0)
    np.testing.assert_array_equal(ends, task.phase_ends())
    assert [f for f, p in zip(factors, task.phases) if p.kind == "transit"] == [3.0] * sum(
        p.kind == "transit" for p in task.phases)
    assert all(f == 1.0 for f, p in zip(factors, task.phases) if p.kind != "transit")


def test_retimer_uniform_squeeze_keeps_waypoints_and_divides_durations():
    r = TemporalRetimer("uniform")
    c = r.CreateDefaultContext()
    ch = chunk()
    r.GetInputPort("chunk").FixValue(c, AbstractValue.Make(ch))
    r.GetInputPort("speed_factors").FixValue(c, AbstractValue.Make(SpeedProfile(4, np.full(5, 2.0))))
    tc = r.GetOutputPort("timed_chunk").Eval(c)
    assert isinstance(tc, TimedChunk) and tc.method == "uniform"
    np.testing.assert_array_equal(tc.chunk.waypoints, ch.waypoints)
    np.testing.assert_allclose(tc.step_durations, 0.0125)
    np.testing.assert_allclose(tc.times, 2.0 + 0.0125 * np.arange(6))
    np.testing.assert_allclose(tc.demo_times, 1.0 + 0.025 * np.arange(6))
    assert tc.duration == pytest.approx(5 * 0.0125)
    r.GetInputPort("speed_factors").FixValue(c, AbstractValue.Make(SpeedProfile(5, np.full(5, 2.0))))
    with pytest.raises(Exception, match="speed factors are for chunk 5"):
        r.GetOutputPort("timed_chunk").Eval(c)
    with pytest.raises(ValueError, match="method"):
        TemporalRetimer("qp-that-does-not-exist")


def test_uniform_squeeze_validates_its_inputs():
    w = np.zeros((4, 2))
    with pytest.raises(ValueError, match=r"speed_factors\[1\]"):
        uniform_squeeze(w, 0.02, [1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="H-1 = 3"):
        uniform_squeeze(w, 0.02, [1.0, 1.0])
    with pytest.raises(ValueError, match="H >= 2"):
        uniform_squeeze(np.zeros((1, 2)), 0.02, [])
    with pytest.raises(ValueError, match="dt_demo"):
        uniform_squeeze(w, -0.02, [1.0, 1.0, 1.0])


def test_reference_command_is_r0_with_feedthrough_from_reference_only():
    cmd, _ = stage_diagram(add_reference_command, 3, 4)
    assert cmd.GetInputPort("reference").size() == 15
    assert cmd.GetInputPort("joint_reading").size() == 4
    assert cmd.GetOutputPort("command").size() == 3
    ref_i = cmd.GetInputPort("reference").get_index()
    jr_i = cmd.GetInputPort("joint_reading").get_index()
    out = cmd.GetOutputPort("command").get_index()
    assert cmd.HasDirectFeedthrough(ref_i, out)
    assert not cmd.HasDirectFeedthrough(jr_i, out)
    c = cmd.CreateDefaultContext()
    cmd.GetInputPort("reference").FixValue(c, np.arange(15.0))
    cmd.GetInputPort("joint_reading").FixValue(c, np.zeros(4))
    np.testing.assert_array_equal(cmd.GetOutputPort("command").Eval(c), [0.0, 1.0, 2.0])


def test_reference_command_is_one_leaf_of_the_callers_diagram():
    b = DiagramBuilder()
    cmd = add_reference_command(b, 3, 4, name="command")
    assert [s.get_name() for s in b.GetSystems()] == ["command/pick_r0"]
    ref = b.AddSystem(ConstantVectorSource(np.arange(15.0)))
    reading = b.AddSystem(ConstantVectorSource(np.zeros(4)))
    b.Connect(ref.get_output_port(), cmd.reference)
    b.Connect(reading.get_output_port(), cmd.joint_reading)
    context = b.Build().CreateDefaultContext()
    out = cmd.command
    assert out.get_system().get_name() == "command/pick_r0"
    np.testing.assert_array_equal(out.Eval(out.get_system().GetMyContextFromRoot(context)), [0.0, 1.0, 2.0])