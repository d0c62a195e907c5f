"""ProprioSensor: ports, and the exact delay of its readings."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial
from pydrake.systems.primitives import TrajectorySource

from _stage_diagram import stage_diagram
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor


def test_ports_and_feedthrough():
    s, _ = stage_diagram(add_proprio_sensor, 6, 0.001, 0.004, 0.05)
    assert s.GetInputPort("q_true").size() == 6
    assert s.GetOutputPort("reading").size() == 7
    assert not s.HasAnyDirectFeedthrough()


def test_initial_reading_is_the_rest_pose():
    s, ports = stage_diagram(add_proprio_sensor, 3, 0.004, 0.004, 0.05)
    c = s.CreateDefaultContext()
    ports.set_initial_q(c, [0.1, 0.2, 0.3])
    s.GetInputPort("q_true").FixValue(c, np.zeros(3))
    np.testing.assert_array_equal(s.GetOutputPort("reading").Eval(c), [0.0, 0.1, 0.2, 0.3])


@pytest.mark.parametrize("dt,h,t_proprio", [
    (0.001, 0.004, 0.050),   # docs/design.md, Reference figures, on the arm's 1 ms step
    (0.001, 0.004, 0.0473),  # not a multiple of the step
    (0.004, 0.004, 0.050),   # LagPlant: sampled at the servo period
    (0.001, 0.004, 0.0),     # no delay
    (0.001, 0.004, 0.0015),  # one step
    (0.002, 0.004, 0.0),
    (0.001, 0.008, 0.054),   # remainder of 6 steps of 8: three samples on a 2 ms grid
    (0.0005, 0.004, 0.0511), # remainder of 6 steps of 8 at 0.5 ms: a 1 ms grid
    (0.001, 0.004, 0.0495),  # remainder of 1 step: the plant step
])
def test_reading_holds_q_delayed_by_t_proprio(dt, h, t_proprio):
    """A piecewise-constant plant output (a ZOH of a fast ramp at dt) through
    the sensor: the reading stamped t holds q(t - t_proprio) exactly, with
    q(s) the value a sampler sees at s (constant on (t_{j-1}, t_j])."""
    rate = 1000.0
    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 10.0], [[1.0, 1.0 + rate * 10.0]])))
    plant = b.AddSystem(ZeroOrderHold(dt, 1))  # value changes just after each t_j to u(t_j)
    sensor = add_proprio_sensor(b, 1, dt, h, t_proprio)
    b.Connect(src.get_output_port(), plant.get_input_port())
    b.Connect(plant.get_output_port(), sensor.q_true)
    log_q = b.AddSystem(VectorLogSink(1, dt))
    log_r = b.AddSystem(VectorLogSink(2, h))
    b.Connect(plant.get_output_port(), log_q.get_input_port())
    b.Connect(sensor.reading, log_r.get_input_port())
    d = b.Build()
    sim = Simulator(d)
    sensor.set_initial_q(sim.get_mutable_context(), [1.0])
    plant_ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant_ctx.SetDiscreteState([1.0])
    sim.AdvanceTo(0.2)
    c = sim.get_context()
    tq = log_q.FindLog(c).sample_times()
    q = log_q.FindLog(c).data()[0]
    reading = log_r.FindLog(c).data()
    checked = 0
    for stamp, value in zip(reading[0], reading[1]):
        if stamp < h / 2:
            continue  # the very first hold value is the rest pose, stamped 0
        s = stamp - t_proprio
        tj = math.ceil(s / dt - 1e-9) * dt
        if tj < 0:
            expected = 1.0
        else:
            expected = q[int(round(tj / dt))]
            assert abs(tq[int(round(tj / dt))] - tj) < 1e-12
        assert value == pytest.approx(expected, abs=1e-9), (stamp, s, tj)
        checked += 1
    assert checked > 0.6 * 0.2 / h  # most of the 0.2 s of ticks
    # The stamps are the servo ticks.
    stamps = reading[0][1:]
    np.testing.assert_allclose(np.diff(stamps), h, atol=1e-12)


@pytest.mark.parametrize("dt,t_proprio,elements", [
    (0.001, 0.050, ["remainder", "delay", "reading"]),  # 12 periods + 2 plant steps
    (0.001, 0.048, ["delay", "reading"]),                # whole periods: no 1 ms element
    (0.001, 0.0015, ["remainder", "reading"]),
    (0.001, 0.0, ["reading"]),
    (0.004, 0.050, ["delay", "reading"]),                # LagPlant
])
def test_only_the_elements_the_delay_needs(dt, t_proprio, elements):
    """Every element is a leaf the simulator visits on every step, and only the
    remainder below one servo period runs at the plant step."""
    s, ports = stage_diagram(add_proprio_sensor, 6, dt, 0.004, t_proprio, name="proprio")
    assert [x.get_name() for x in s.GetSystems()] == [f"proprio/{e}" for e in elements]
    assert [x.get_name() for x in ports.leaves] == [f"proprio/{e}" for e in elements]
    assert not s.HasAnyDirectFeedthrough()
    assert ports.q_true.size() == 6 and ports.reading.size() == 7


@pytest.mark.parametrize("dt,h,t_proprio,period", [
    (0.001, 0.004, 0.050, 0.002),   # 2 steps of 4: one hold at 2 ms, two events per tick
    (0.001, 0.004, 0.0473, 0.001),  # 3 steps of 4: only the plant step holds t_k - 3 dt
    (0.001, 0.004, 0.0015, 0.001),
    (0.001, 0.008, 0.054, 0.002),   # 6 of 8: gcd 2
    (0.0001, 0.004, 0.050, 0.0001), # 20 of 40: 40 / 20 is not a power of two
])
def test_remainder_runs_on_the_coarsest_exact_grid(dt, h, t_proprio, period):
    """The remainder's events are the costly ones (they fire between ticks):
    it runs on the coarsest grid whose times are the plant's own step times."""
    s = add_proprio_sensor(DiagramBuilder(), 6, dt, h, t_proprio)
    assert s.remainder_period == period
    remainder = [x for x in s.leaves if x.get_name() == "proprio/remainder"][0]
    timing = remainder.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (timing.period_sec(), timing.offset_sec()) == (period, 0.0)


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="t_proprio"):
        add_proprio_sensor(DiagramBuilder(), 6, 0.001, 0.004, -0.01)
    with pytest.raises(ValueError, match="period"):
        add_proprio_sensor(DiagramBuilder(), 6, 0.003, 0.004, 0.05)
