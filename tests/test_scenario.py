"""Scenarios: defaults, named files, overrides, and errors that name the field."""

import pytest

from rtvla.diagrams.scenario import (Scenario, ScenarioError, apply_overrides, dump_scenario, load_scenario,
                                     scenario_names, validate)


def test_defaults_are_the_papers_figures():
    s = load_scenario("default")
    assert (s.delays.t_readout, s.delays.t_camera, s.delays.t_proprio) == (0.033, 0.055, 0.050)
    assert s.plant.tau == 0.15 and s.servo_period == 0.004 and s.plant.plant_step == 0.001
    assert s.executor.horizon == 15 and s.policy.horizon == 50 and s.camera.fps == 30.0


def test_every_named_scenario_loads_and_validates():
    names = scenario_names()
    assert {"default", "lag", "fast3x"} <= set(names)
    for name in names:
        validate(load_scenario(name))
    assert load_scenario("lag").plant.kind == "lag"
    assert load_scenario("fast3x").speed.factor == 3.0


def test_overrides_apply_and_round_trip_through_yaml(tmp_path):
    s = load_scenario("default", "{speed: {factor: 2.5}, policy: {latency: {mean: 0.08}}, seed: 4}")
    assert s.speed.factor == 2.5 and s.policy.latency.mean == 0.08 and s.seed == 4
    assert s.delays.t_camera == 0.055  # untouched fields keep their values
    f = tmp_path / "resolved.yaml"
    f.write_text(dump_scenario(s))
    assert load_scenario(str(f)) == s


@pytest.mark.parametrize("override,field", [
    ("{delays: {t_camera: -0.01}}", "delays.t_camera"),
    ("{delays: {t_proprio: -1}}", "delays.t_proprio"),
    ("{delays: {t_readout: .nan}}", "delays.t_readout"),
    ("{camera: {fps: 0}}", "camera.fps"),
    ("{camera: {fps: -30}}", "camera.fps"),
    ("{policy: {horizon: 1}}", "policy.horizon"),
    ("{executor: {horizon: 0}}", "executor.horizon"),
    ("{speed: {factor: 0}}", "speed.factor"),
    ("{speed: {factor: 1e9}}", "speed.factor"),  # hung generating a 1e10 s demonstration
    ("{task: {name: pick_and_latch}, policy: {kind: surrogate}, speed: {transit_factor: 1e9}}",
     "speed.transit_factor"),
    ("{duration: 0}", "duration"),
    ("{plant: {kind: rubber}}", "plant.kind"),
    ("{servo_period: 0.0045}", "servo_period"),
    ("{executor: {mode: eager}}", "executor.mode"),
    ("{speed: {transit_factor: 3.0}}", "speed.transit_factor"),
    ("{speed: {transit_factor: -1.0}}", "speed.transit_factor"),
    ("{executor: {deadline: -1}}", "executor.deadline"),
    ("{policy: {latency: {kind: uniform, mean: 0.01, spread: 0.02}}}", "policy.latency.spread"),
])
def test_bad_values_name_the_field(override, field):
    with pytest.raises(ScenarioError, match=f"scenario.{field}"):
        load_scenario("default", override)


@pytest.mark.parametrize("override,words", [
    ("{delays: {t_cam: 0.01}}", ["unknown key 'delays.t_cam'", "t_camera"]),
    ("{camra: {fps: 10}}", ["unknown key 'camra'"]),
    ("{camera: 30}", ["camera must be a mapping"]),
    ("{camera: {fps: fast}}", ["camera.fps must be a number"]),
    ("{policy: {horizon: 2.5}}", ["policy.horizon must be an integer"]),
    ("{plant: {gravity_compensation: 1}}", ["plant.gravity_compensation must be true or false"]),
    ("{initial_q: [0, a]}", ["initial_q must be a list of numbers"]),
    ("[1, 2]", ["expected a YAML mapping"]),
    ("{seed: [1", ["not valid YAML"]),
])
def test_bad_overrides_name_the_key(override, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("default", override)
    for w in words:
        assert w in str(e.value)


def test_unknown_scenario_name_lists_the_known_ones(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*default"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(str(tmp_path / "missing.yaml"))


def test_initial_q_length_is_checked_against_the_arm():
    s = apply_overrides(Scenario(), "{initial_q: [0.0, 0.1]}")
    with pytest.raises(ScenarioError, match="scenario.initial_q must have 6 entries"):
        validate(s, num_joints=6)


def test_initial_q_outside_the_joint_limits_is_a_scenario_error():
    from rtvla.diagrams.closed_loop import build

    with pytest.raises(ScenarioError, match=r"scenario.initial_q \[9.0, .*outside the arm's joint limits \(lower"):
        build(load_scenario("lag", "{initial_q: [9, 0, 0, 0, 0, 0]}"))


def test_numbers_in_exponent_form_that_yaml_reads_as_text_are_numbers():
    # YAML 1.1 (Drake's reader) reads 5e-2, 1E-2 and 1.0e2 as text; 1.0e+2 as a number.
    s = load_scenario("default", "{delays: {t_proprio: 5e-2, t_camera: 1E-2}, camera: {fps: 1.0e2}, "
                                 "initial_q: [0, 1e-1, 0, 0, 0, 0], policy: {latency: {mean: 1.0e+2}}}")
    assert (s.delays.t_proprio, s.delays.t_camera, s.camera.fps) == (0.05, 0.01, 100.0)
    assert s.initial_q == [0.0, 0.1, 0.0, 0.0, 0.0, 0.0] and s.policy.latency.mean == 100.0
    assert s.delays.t_readout == 0.033  # the fields not named keep their values
    effects = "{plant: {effects: [{name: lag_tau, params: {tau: [1.5e-1, 2e-1]}}]}}"
    assert apply_overrides(Scenario(), effects).plant.effects[0].params["tau"] == [0.15, 0.2]
    # Text that is not a number stays an error; an integer field takes no exponent form.
    for override, words in (("{camera: {fps: 1e}}", "camera.fps must be a number, got '1e'"),
                            ("{camera: {fps: 1.2.3e-1}}", "camera.fps must be a number"),
                            ("{seed: 1e3}", "seed must be an integer, got '1e3'")):
        with pytest.raises(ScenarioError, match=words):
            load_scenario("default", override)


def test_a_scenario_file_with_exponent_numbers_loads(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("plant: {kind: lag}\ndelays: {t_proprio: 2e-2}\n")
    s = load_scenario(str(f))
    assert s.plant.kind == "lag" and s.delays.t_proprio == 0.02
    assert load_scenario(str(f), "{delays: {t_camera: 3e-2}}").delays.t_proprio == 0.02


def test_a_path_that_is_no_scenario_file_and_an_empty_file_are_clear_errors(tmp_path):
    with pytest.raises(ScenarioError, match=r"give a scenario name \(default, .*\) or a scenario file ending in .yaml"):
        load_scenario(str(tmp_path))  # a folder
    (tmp_path / "log.csv").write_text("t,q\n")
    with pytest.raises(ScenarioError, match="or a scenario file ending in .yaml or .yml"):
        load_scenario(str(tmp_path / "log.csv"))
    (tmp_path / "empty.yaml").write_text("\n")
    with pytest.raises(ScenarioError, match="empty.yaml' is empty"):  # before: a TypeError from the YAML loader
        load_scenario(str(tmp_path / "empty.yaml"))
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(ScenarioError, match="dir.yaml' is a folder"):
        load_scenario(str(tmp_path / "dir.yaml"))
    s = load_scenario("lag")
    for nothing in ("", "# a comment only", "{}"):
        t = apply_overrides(s, nothing)
        assert t == s and t is not s and t.delays is not s.delays


def test_the_acados_back_end_without_its_package_is_refused_before_the_run(monkeypatch):
    from rtvla.models.mpc import acados_backend as mpc_acados

    monkeypatch.setattr(mpc_acados, "installed", lambda: False)
    with pytest.raises(ScenarioError, match="scenario.command.backend is 'acados', but the acados back-end needs"):
        load_scenario("mpc3x", "{command: {backend: acados}}")
    load_scenario("mpc3x", "{command: {backend: osqp}}")  # the others need nothing
    load_scenario("default", "{command: {backend: acados}}")  # command = reference: no MPC, no solver


def test_the_mpc_compensates_the_arms_tau(capsys):
    s = load_scenario("default", "{plant: {tau: 0.12}, command: {kind: mpc}}")
    assert s.command.lag_mpc_args(s.plant.tau)["tau"] == 0.12
    assert not hasattr(s.command, "tau")  # one tau per scenario: the arm's
    assert "command:\n  tau" not in dump_scenario(s)


def test_the_old_command_tau_field_equal_to_the_arms_is_dropped_with_a_note(capsys):
    # A delays YAML of an older `rtvla calibrate` wrote the measured tau twice.
    old = "{delays: {t_proprio: 0.047}, plant: {tau: 0.1436}, command: {tau: 0.1436}}"
    s = load_scenario("default", old)
    assert s.plant.tau == 0.1436 and s.delays.t_proprio == 0.047
    err = capsys.readouterr().err
    assert "note: override: command.tau (0.1436) is no longer a scenario field" in err and "plant.tau" in err
    # equal to the plant.tau the scenario already has; the only key given: nothing else changes
    s = load_scenario("default", "{command: {tau: 0.15}}")
    assert s == load_scenario("default")
    assert "command.tau" in capsys.readouterr().err


@pytest.mark.parametrize("override", ["{command: {tau: 0.2}}", "{plant: {tau: 0.1}, command: {kind: mpc, tau: 0.15}}"])
def test_an_old_command_tau_that_differs_from_the_arms_is_refused(override):
    with pytest.raises(ScenarioError, match=r"command.tau is no longer a scenario field: the MPC compensates "
                                            r"the arm's lag, plant.tau .*write plant: \{tau: 0.\d+\}"):
        load_scenario("default", override)
