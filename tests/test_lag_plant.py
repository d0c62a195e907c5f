"""LagPlant: ports, feedthrough, the exact step response and the recursion
q[k+1] = a q[k] + (1 - a) y[k]."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from _stage_diagram import stage_diagram
from rtvla.analysis.step_response import fit_first_order
from rtvla.systems.plant.lag_plant import add_lag_plant

N, TAU, H = 6, 0.15, 0.004
A = math.exp(-H / TAU)


def _simulate(source, duration, q_start=None, initial_q=None):
    """Run the lag plant (N, TAU, H) driven by `source`; log q, v and the command every period h."""
    builder = DiagramBuilder()
    plant = add_lag_plant(builder, N, TAU, H, initial_q=initial_q)
    src = builder.AddSystem(source)
    builder.Connect(src.get_output_port(), plant.command)
    logs = [LogVectorOutput(port, builder, H) for port in (plant.q, plant.v, src.get_output_port())]
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    if q_start is not None:
        plant.set_initial_q(context, q_start)
    simulator.AdvanceTo(duration)
    found = [log.FindLog(context) for log in logs]
    return found[0].sample_times(), found[0].data(), found[1].data(), found[2].data()


def test_ports_sizes_and_feedthrough():
    plant, ports = stage_diagram(add_lag_plant, N, TAU, H)
    assert ports.num_joints == N and ports.q_read is ports.q
    assert plant.num_input_ports() == 1 and plant.num_output_ports() == 2
    assert plant.get_input_port(0).get_name() == "command"
    assert plant.GetInputPort("command").size() == N
    assert plant.get_output_port(0).get_name() == "q" and plant.get_output_port(1).get_name() == "v"
    assert plant.GetOutputPort("q").size() == N and plant.GetOutputPort("v").size() == N
    assert not plant.HasDirectFeedthrough(0, 0)
    assert not plant.HasDirectFeedthrough(0, 1)
    assert not plant.HasAnyDirectFeedthrough()
    context = plant.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), np.zeros(N))


def test_initial_q_and_set_initial_q():
    q0 = np.linspace(-0.5, 0.5, N)
    plant, ports = stage_diagram(add_lag_plant, N, TAU, H, initial_q=q0)
    context = plant.CreateDefaultContext()
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), q0)
    np.testing.assert_array_equal(plant.GetOutputPort("v").Eval(context), np.zeros(N))
    ports.set_initial_q(context, -q0)
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), -q0)
    with pytest.raises(ValueError, match="q"):
        ports.set_initial_q(context, np.zeros(N - 1))


@pytest.mark.parametrize(
    "args, word",
    [((0, TAU, H), "num_joints"), ((N, 0.0, H), "tau"), ((N, TAU, -H), "period"), ((N, TAU, H, np.zeros(2)), "initial_q")],
)
def test_bad_arguments_raise(args, word):
    with pytest.raises(ValueError, match=word):
        add_lag_plant(DiagramBuilder(), *args)


def test_step_response_fits_tau_exactly():
    q0 = np.zeros(N)
    target = np.linspace(0.05, 0.3, N)
    t, q, _, _ = _simulate(ConstantVectorSource(target), 1.0, initial_q=q0)
    for j in range(N):
        fit = fit_first_order(t, q[j], 0.0, q0[j], target[j])
        assert fit.tau == pytest.approx(TAU, rel=1e-6)
        assert fit.dead_time == pytest.approx(0.0, abs=1e-9)
        assert fit.rms_residual < 1e-9


def test_recursion_holds_exactly():
    """With an arbitrary command sequence y[k] (held on [t_k, t_k+1)), the logged
    q at t_k satisfies q[k+1] = a q[k] + (1-a) y[k], and v[k] = (q[k]-q[k-1])/h."""
    rng = np.random.default_rng(7)
    steps = 100
    y = rng.uniform(-1.0, 1.0, size=(N, steps + 1))
    # Change the command half-way between samples so that the value the plant
    # samples at t_k is unambiguous.
    breaks = np.concatenate([[0.0], (np.arange(1, steps + 1) - 0.5) * H, [(steps + 1) * H]])
    command = PiecewisePolynomial.ZeroOrderHold(breaks, np.column_stack([y, y[:, -1]]))
    q0 = rng.uniform(-1.0, 1.0, N)
    t, q, v, y_logged = _simulate(TrajectorySource(command), steps * H, q_start=q0)
    np.testing.assert_allclose(t, np.arange(steps + 1) * H, atol=1e-12)
    np.testing.assert_array_equal(y_logged, y[:, : steps + 1])
    np.testing.assert_array_equal(q[:, 0], q0)
    a = A
    np.testing.assert_allclose(q[:, 1:], a * q[:, :-1] + (1.0 - a) * y[:, :steps], rtol=0, atol=1e-13)
    np.testing.assert_allclose(v[:, 1:], (q[:, 1:] - q[:, :-1]) / H, rtol=0, atol=1e-10)


def test_its_leaves_join_the_callers_diagram_and_depend_on_the_state_not_on_time():
    """The leaves are the caller's, named "<name>/<element>" (no nested
    diagram); q and v change when the plant steps, not when time passes."""
    builder = DiagramBuilder()
    plant = add_lag_plant(builder, N, TAU, H, name="lag")
    src = builder.AddSystem(ConstantVectorSource(np.ones(N)))
    builder.Connect(src.get_output_port(), plant.command)
    diagram = builder.Build()
    assert {"lag/lag", "lag/split"} <= {s.get_name() for s in diagram.GetSystems()}
    assert all(type(s).__name__ != "Diagram" for s in diagram.GetSystems())
    context = diagram.CreateDefaultContext()
    for port in (plant.q, plant.v):
        port.Eval(port.get_system().GetMyContextFromRoot(context))
        context.SetTime(context.get_time() + 1e-4)
        assert not port.cache_entry().is_out_of_date(port.get_system().GetMyContextFromRoot(context))
