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

from rtvla.analysis.step_response import fit_first_order
from rtvla.systems.plant.lag_plant import LagPlant

N, TAU, H = 6, 0.15, 0.004


def _simulate(plant, source, duration, q_start=None):
    """Run `plant` driven by `source`; log q, v and the command every period h."""
    builder = DiagramBuilder()
    builder.AddSystem(plant.diagram)
    src = builder.AddSystem(source)
    builder.Connect(src.get_output_port(), plant.GetInputPort("command"))
    logs = [LogVectorOutput(port, builder, plant.period)
            for port in (plant.GetOutputPort("q"), plant.GetOutputPort("v"), src.get_output_port())]
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    if q_start is not None:
        plant.set_initial_q(plant.GetMyMutableContextFromRoot(context), q_start)
    simulator.AdvanceTo(duration)
    found = [log.FindLog(context) for log in logs]
    return found[0].sample_times(), found[0].data(), found[1].data(), found[2].data()


def test_ports_sizes_and_feedthrough():
    plant = LagPlant(N, TAU, H)
    assert plant.num_input_ports() == 1 and plant.num_output_ports() == 2
    assert plant.get_input_port(0).get_name() == "command"
    assert plant.GetInputPort("command").size() == N
    assert plant.get_output_port(0).get_name() == "q" and plant.get_output_port(1).get_name() == "v"
    assert plant.GetOutputPort("q").size() == N and plant.GetOutputPort("v").size() == N
    assert not plant.HasDirectFeedthrough(0, 0)
    assert not plant.HasDirectFeedthrough(0, 1)
    assert not plant.HasAnyDirectFeedthrough()
    assert plant.a == pytest.approx(math.exp(-H / TAU), rel=1e-15)
    context = plant.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), np.zeros(N))


def test_initial_q_and_set_initial_q():
    q0 = np.linspace(-0.5, 0.5, N)
    plant = LagPlant(N, TAU, H, initial_q=q0)
    context = plant.CreateDefaultContext()
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), q0)
    np.testing.assert_array_equal(plant.GetOutputPort("v").Eval(context), np.zeros(N))
    plant.set_initial_q(context, -q0)
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), -q0)
    with pytest.raises(ValueError, match="q"):
        plant.set_initial_q(context, np.zeros(N - 1))


@pytest.mark.parametrize(
    "args, word",
    [((0, TAU, H), "num_joints"), ((N, 0.0, H), "tau"), ((N, TAU, -H), "period"), ((N, TAU, H, np.zeros(2)), "initial_q")],
)
def test_bad_arguments_raise(args, word):
    with pytest.raises(ValueError, match=word):
        LagPlant(*args)


def test_step_response_fits_tau_exactly():
    q0 = np.zeros(N)
    target = np.linspace(0.05, 0.3, N)
    t, q, _, _ = _simulate(LagPlant(N, TAU, H, initial_q=q0), ConstantVectorSource(target), 1.0)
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
    plant = LagPlant(N, TAU, H)
    t, q, v, y_logged = _simulate(plant, TrajectorySource(command), steps * H, q_start=q0)
    np.testing.assert_allclose(t, np.arange(steps + 1) * H, atol=1e-12)
    np.testing.assert_array_equal(y_logged, y[:, : steps + 1])
    np.testing.assert_array_equal(q[:, 0], q0)
    a = plant.a
    np.testing.assert_allclose(q[:, 1:], a * q[:, :-1] + (1.0 - a) * y[:, :steps], rtol=0, atol=1e-13)
    np.testing.assert_allclose(v[:, 1:], (q[:, 1:] - q[:, :-1]) / H, rtol=0, atol=1e-10)


def test_built_into_the_callers_diagram_it_is_the_same_plant_bit_for_bit():
    """``builder=``: the leaves join the caller's diagram (no nested diagram);
    the recursion is the same to the last bit."""
    rng = np.random.default_rng(3)
    steps = 50
    y = rng.uniform(-1.0, 1.0, size=(N, steps + 1))
    breaks = np.concatenate([[0.0], (np.arange(1, steps + 1) - 0.5) * H, [(steps + 1) * H]])
    command = PiecewisePolynomial.ZeroOrderHold(breaks, np.column_stack([y, y[:, -1]]))
    q0 = rng.uniform(-1.0, 1.0, N)
    runs = []
    for inline in (False, True):
        builder = DiagramBuilder()
        plant = LagPlant(N, TAU, H, builder=builder, name="lag") if inline else LagPlant(N, TAU, H)
        if not inline:
            builder.AddSystem(plant.diagram)
        src = builder.AddSystem(TrajectorySource(command))
        builder.Connect(src.get_output_port(), plant.GetInputPort("command"))
        logs = [LogVectorOutput(plant.GetOutputPort(p), builder, H) for p in ("q", "v")]
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        plant.set_initial_q(plant.GetMyMutableContextFromRoot(context), q0)
        simulator.AdvanceTo(steps * H)
        runs.append([log.FindLog(context).data() for log in logs])
        if inline:
            assert {"lag/lag", "lag/split"} <= {s.get_name() for s in diagram.GetSystems()}
            # q and v change when the plant steps, not when time passes.
            for port in (plant.GetOutputPort("q"), plant.GetOutputPort("v")):
                owner = port.get_system().GetMyContextFromRoot(context)
                port.Eval(owner)
                context.SetTime(context.get_time() + 1e-4)
                assert not port.cache_entry().is_out_of_date(port.get_system().GetMyContextFromRoot(context))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
