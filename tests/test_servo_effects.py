"""ServoEffects: the Drake plant path with fitted effects
equals the gap workflow's numpy replay, effect by effect; bad effects are
named; a scenario with effects runs."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from rtvla.analysis.gap.fit import GapData
from rtvla.analysis.gap.model import ServoModel, predict_readings
from rtvla.models import arm
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor
from rtvla.models.servo.effects import check_effects
from rtvla.systems.plant.servo_effects import ServoEffects
from rtvla.systems.plant.with_effects import add_servo_effects, arm_gravity

H, TAU, T_PROPRIO, K = 0.004, 0.15, 0.05, 500
N = arm.NUM_JOINTS

CASES = {
    "dead_time": {"d": [0.015, 0.006, -0.01, 0.0, 0.03, 0.0021]},
    "lag_tau": {"tau": [0.1, 0.2, 0.26, 0.15, 0.05, 0.3]},
    "second_order": {"wn": [20.0, 14.0, 10.0, 25.0, 8.0, 30.0], "zeta": [0.35, 0.5, 0.25, 0.7, 1.1, 0.2]},
    "velocity_saturation": {"vmax": [1.4, 1.0, 0.6, 0.3, 2.0, 0.8]},
    "acceleration_saturation": {"amax": [12.0, 7.0, 4.0, 2.0, 20.0, 5.0]},
    "coulomb_friction": {"e_c": [0.003, 0.006, 0.012, 0.0, 0.02, 0.001]},
    "stiction": {"e_s": [0.006, 0.01, 0.016, 0.004, 0.03, 0.0], "e_c": [0.002, 0.003, 0.005, 0.004, 0.01, 0.0]},
    "backlash": {"b": [0.005, 0.01, 0.02, 0.0, 0.04, 0.002]},
    "gravity_sag": {"c": [0.001, 0.002, 0.004, -0.003, 0.01, 0.0]},
    "quantisation": {"delta": [0.003, 0.006, 0.012, 0.0, 0.001, 0.02]},
}


def _commands():
    t = H * np.arange(K)
    w = np.array([1.1, 0.7, 1.9, 2.5, 0.9, 1.4])
    y = arm.HOME_Q + 0.3 * np.sin(2 * np.pi * 0.6 * t[:, None] * w[None, :])
    y[250:] += 0.2  # a step: saturations, overshoot, breakaway
    return y


def _drake_readings(effects, y, q0):
    b = DiagramBuilder()
    plant = add_lag_plant(b, N, tau=TAU, period=H, initial_q=q0, name="plant")
    wrapped = add_servo_effects(b, plant, effects, TAU, H, H, q0)
    sensor = add_proprio_sensor(b, N, H, H, T_PROPRIO - wrapped.reading_shift, q0, name="proprio")
    b.Connect(wrapped.q_read, sensor.q_true)
    b.ExportInput(wrapped.command, "command")
    b.ExportOutput(sensor.reading, "reading")
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    wrapped.set_initial_q(ctx, q0)
    sensor.set_initial_q(ctx, wrapped.reading_at_rest(q0))
    out = np.empty((K, N))
    for k in range(K):
        diagram.get_input_port(0).FixValue(ctx, y[k])
        sim.AdvanceTo((k + 1) * H)  # the reading stamped k h is on the output after t_k
        r = diagram.GetOutputPort("reading").Eval(ctx)
        assert r[0] == pytest.approx(k * H)
        out[k] = r[1:]
    return out


@pytest.mark.parametrize("name", sorted(CASES))
def test_drake_effects_equal_the_replay(name):
    y = _commands()
    q0 = y[0].copy()
    values = {k: np.asarray(v) for k, v in CASES[name].items()}
    model = ServoModel(TAU, H, T_PROPRIO).with_effect(name, values)
    stamps = H * np.arange(K)
    gravity = None
    if name == "gravity_sag":
        from rtvla.analysis.gap.fit import arm_gravity as grid_gravity
        from rtvla.analysis.gap.model import simulate_grid

        gravity = grid_gravity(simulate_grid(ServoModel(TAU, H, T_PROPRIO), y, q0))
    data = GapData(0.0, y, q0, [stamps] * N, [None] * N, stamps[-1], gravity)
    replay = np.column_stack(predict_readings(model, data))
    drake = _drake_readings({name: CASES[name]}, y, q0)
    nominal = np.column_stack(predict_readings(ServoModel(TAU, H, T_PROPRIO), data))
    assert np.max(np.abs(replay - nominal)) > 1e-4  # the effect is visible in this test
    if name in ("backlash", "gravity_sag", "quantisation"):
        assert np.array_equal(drake, replay)  # no dynamics effect: the same arithmetic
    elif name == "dead_time":  # the blend's fraction of d + reading_shift, not of d: rounding
        assert np.max(np.abs(drake - replay)) < 1e-12
    else:
        assert np.max(np.abs(drake - replay)) < 1e-9


def test_no_dynamics_effect_passes_the_command_through():
    s = ServoEffects(2, {"backlash": {"b": [0.01, 0.0]}}, TAU, H)
    ctx = s.CreateDefaultContext()
    s.GetInputPort("command").FixValue(ctx, [0.3, -0.2])
    s.GetInputPort("q_plant").FixValue(ctx, [0.0, 0.0])
    assert np.array_equal(s.GetOutputPort("command_out").Eval(ctx), [0.3, -0.2])
    assert s.HasDirectFeedthrough(s.GetInputPort("q_plant").get_index(), s.GetOutputPort("q_link").get_index())


@pytest.mark.parametrize("effects,match", [
    ({"friction": {"e_c": [0.0]}}, "unknown effect 'friction'"),
    ({"dead_time": {"tau": [0.0]}}, "takes the parameters d; unknown tau; missing d"),
    ({"dead_time": {"d": [0.0, 0.1, 0.2]}}, "dead_time.d must be 1 or 2"),
    ({"lag_tau": {"tau": [-0.1]}}, "lag_tau.tau out of range"),
    ({"lag_tau": {"tau": [0.1]}, "second_order": {"wn": [10.0], "zeta": [0.5]}}, "alternatives"),
])
def test_bad_effects_are_named(effects, match):
    with pytest.raises(ValueError, match=match):
        check_effects(effects, 2)


def test_scenario_effects_validated_and_run():
    from rtvla.diagrams.closed_loop import run
    from rtvla.diagrams.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=r"plant.effects\[0\].*unknown effect 'sag'"):
        load_scenario("lag", "{plant: {effects: [{name: sag, params: {c: [0.1]}}]}}")
    with pytest.raises(ScenarioError, match=r"unknown key 'plant.effects\[0\].param'; valid keys under 'plant.effects\[0\]': name, params"):
        load_scenario("lag", "{plant: {effects: [{name: backlash, param: {b: [0.1]}}]}}")
    with pytest.raises(ScenarioError, match="reading cannot come before its stamp"):
        load_scenario("lag", "{plant: {effects: [{name: dead_time, params: {d: [-0.2]}}]}}")
    base = run(load_scenario("lag", "{duration: 1.0}"))
    s = load_scenario("lag", "{duration: 1.0, plant: {effects: [{name: quantisation, params: {delta: [0.01]}}, "
                             "{name: velocity_saturation, params: {vmax: [0.2]}}]}}")
    res = run(s)
    cols = [f"proprio.q[{j}]" for j in range(N)]
    r = res.log[cols].to_numpy()
    assert np.allclose(r / 0.01, np.round(r / 0.01), atol=1e-9)  # quantised readings
    v = res.log[[f"plant.v[{j}]" for j in range(N)]].to_numpy()
    assert np.abs(v).max() <= 0.2 + 1e-9 < np.abs(base.log[[f"plant.v[{j}]" for j in range(N)]].to_numpy()).max()
