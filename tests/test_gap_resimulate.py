"""The gap workflow's Drake re-simulation: the scenario with
the fitted effects, re-simulated through the closed loop's own plant systems,
predicts what the numpy replay predicts."""

import numpy as np
import pytest

from rtvla.analysis.gap.fit import arm_gravity, prepare, residuals
from rtvla.analysis.gap.model import ServoModel
from rtvla.analysis.gap.resimulate import model_from_scenario, resimulate, scenario_with_effects
from rtvla.analysis.gap.synthetic import make_log
from rtvla.diagrams.scenario import load_scenario


@pytest.mark.parametrize("effects", [
    [("stiction", {"e_s": 0.01, "e_c": 0.003}), ("dead_time", {"d": -0.01})],
    [("second_order", {"wn": 14.0, "zeta": 0.5}), ("backlash", {"b": 0.01}), ("camera_offset", {"o": 0.02})],
])
def test_drake_resimulation_equals_the_replay(effects):
    s = make_log(effects, seed=3, duration=3.0)
    data = prepare(s.log, 0.004, 0.05, gravity_fn=arm_gravity)
    scenario = scenario_with_effects(load_scenario("lag"), s.truth, 6)
    assert [e.name for e in scenario.plant.effects] == [n for n, _ in effects if n != "camera_offset"]
    if any(n == "camera_offset" for n, _ in effects):
        assert scenario.delays.t_camera == pytest.approx(0.055 + 0.02)
    drake = [m - p for m, p in zip(data.measured, resimulate(scenario, data))]
    replay = residuals(s.truth, data)
    assert max(float(np.max(np.abs(a - b))) for a, b in zip(drake, replay)) < 1e-9
    # and the scenario reads back as the same replay model
    back = model_from_scenario(scenario)
    assert set(back.effects) == {n for n, _ in effects if n != "camera_offset"}


def test_nominal_resimulation_is_the_nominal_replay():
    s = make_log([], seed=4, duration=2.0)
    data = prepare(s.log, 0.004, 0.05)
    drake = [m - p for m, p in zip(data.measured, resimulate(load_scenario("lag"), data))]
    replay = residuals(ServoModel(0.15, 0.004, 0.05), data)
    assert all(np.array_equal(a, b) for a, b in zip(drake, replay))
