"""The SpeedAdapter with a learned speed model."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rtvla.diagrams.closed_loop import build, simulate
from rtvla.diagrams.scenario import ScenarioError, load_scenario
from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.speed import regression
from rtvla.models.speed.features import FEATURE_NAMES
from rtvla.models.speed.model_file import SpeedModelError
from rtvla.systems.messages import ActionChunk
from rtvla.systems.server.speed_adapter import SpeedAdapter

KIN = ToolKinematics()


class Fixed:
    """A stand-in model that says ``value`` whatever it sees."""

    def __init__(self, value):
        self.value = value
        self.seen = None

    def factor(self, features):
        self.seen = features
        return self.value


def chunk():
    w = arm.HOME_Q + np.outer(np.linspace(0, 0.3, 50), np.ones(6))
    return ActionChunk(chunk_id=1, request_id=1, waypoints=w, dt_demo=0.025, s_start=2.0, t_start=1.07,
                       t_request=1.0, t_answer=1.05)


@settings(max_examples=200, deadline=None)
@given(out=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6)),
       factor=st.floats(0.05, 20.0), cap=st.floats(0.5, 6.0))
def test_the_cap_holds_for_any_model_output(out, factor, cap):
    a = SpeedAdapter(factor, model=Fixed(out), cap=cap, kinematics=KIN)
    f = a.speed_model(chunk())
    assert f.shape == (49,)
    assert np.all(np.isfinite(f)) and np.all(f > 0) and np.all(f <= cap)
    if isinstance(out, (int, float)) and math.isfinite(out) and out > 0:
        assert f[0] == pytest.approx(min(max(factor * out, min(1.0, factor)), cap))


def test_speed_factor_multiplies_the_model_output_and_the_model_sees_the_features():
    m = Fixed(1.5)
    f = SpeedAdapter(2.0, model=m, cap=4.0, kinematics=KIN).speed_model(chunk())
    np.testing.assert_allclose(f, 3.0)
    assert m.seen.shape == (len(FEATURE_NAMES),) and m.seen[0] == 2.0  # s_start
    np.testing.assert_allclose(SpeedAdapter(2.0, model=Fixed(3.0), cap=4.0, kinematics=KIN).speed_model(chunk()), 4.0)


def test_a_learned_scenario_runs_its_model_file_and_bad_files_are_named(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, len(FEATURE_NAMES)))
    path = regression.train(x, np.full(200, 2.5), regression.RegressionConfig(epochs=200)).save(tmp_path / "m.pt")
    s = load_scenario("latch", f"{{plant: {{kind: lag}}, duration: 2.0, speed: {{kind: learned, model: '{path}', "
                               f"cap: 2.2}}}}")
    loop = build(s)
    sim, _ = simulate(loop)
    recs = loop.executor.splice_log(loop.executor.GetMyContextFromRoot(sim.get_context()))
    factors = np.concatenate([r["timed_chunk"].speed_factors for r in recs if r.get("timed_chunk") is not None])
    assert factors.size > 0
    np.testing.assert_allclose(factors, 2.2)  # the model says ~2.5: the cap wins
    with pytest.raises(SpeedModelError, match="missing.pt"):
        build(load_scenario("latch", f"{{speed: {{kind: learned, model: '{tmp_path / 'missing.pt'}'}}}}"))
    with pytest.raises(ScenarioError, match="speed.kind"):
        load_scenario("latch", "{speed: {kind: guessed}}")
    with pytest.raises(ScenarioError, match="speed.model"):
        load_scenario("default", "{speed: {kind: learned}}")


def test_every_task_ships_a_model_with_its_training_command_and_a_learned_scenario_uses_it():
    from rtvla.models.speed.load import load_speed_model, shipped_model_path
    from rtvla.models.tasks import tasks

    for name in tasks():
        m = load_speed_model(shipped_model_path(name))
        # A failure-rate model's command, or a throttle collection's day model retrained.
        assert m.training["command"].startswith(("rtvla train-speed", "python3 -m rtvla.analysis.speed_retrain"))
        assert m.training["task"] == name
        assert min(m.training["seeds"]) >= 10000  # never the evaluation seeds 0..99
    loop = build(load_scenario("latch", "{plant: {kind: lag}, speed: {kind: learned}}"))
    assert loop.adapter.model is not None and loop.adapter.model.training["task"] == "pick_and_latch"
    with pytest.raises(SpeedModelError, match="ships no speed model"):
        shipped_model_path("no_such_task")
