"""The Scenario: every number that defines an episode, as a typed dataclass tree.

Named scenarios are YAML files in ``rtvla/diagrams/scenarios/`` (or any YAML
file given by path); each holds only what differs from the defaults below,
which are the paper's and the reference figures of docs/design.md. Overrides are YAML text, e.g.
``{plant: {kind: lag}, speed: {factor: 3.0}}``. Loading uses Drake's
``yaml_load_typed``; the resolved scenario is written beside every result with
``yaml_dump_typed`` so that any result can be reproduced exactly.

Every bad value is reported as a ``ScenarioError`` naming the field by its
dotted path (``delays.t_camera``) and what is wrong with it.
"""



import copy
import dataclasses
import math
import re
import sys
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed

from rtvla.diagrams.scenario_faults import FaultsConfig, validate_faults
from rtvla.models.arguments import nonnegative_finite, one_of, positive_finite
from rtvla.models.chunk_plan import MODES as EXECUTOR_MODES, ON_INVALID_CHUNK
from rtvla.models.demo_path import KINDS as DEMO_KINDS
from rtvla.models.latency_estimate import ESTIMATES
from rtvla.models.mpc import acados_backend
from rtvla.models.mpc.problem import MpcLimits, MpcWeights
from rtvla.models.retiming import DEFAULT_A_MAX, DEFAULT_V_MAX, METHODS as RETIMING_METHODS, RetimingLimits
from rtvla.models.servo.effects import check_effects, reading_shift
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU
from rtvla.models.tasks import INTERVENTION_TIME, tasks


class ScenarioError(ValueError):
    """A scenario value, key or name that cannot be used."""


@dataclass
class EffectConfig:
    """One effect fitted by ``rtvla gap``, added to the plant path
    (``rtvla.systems.plant.servo_effects.ServoEffects``).

    Args:
        name: an effect of ``rtvla.models.servo.effects.PARAMS`` (``dead_time``,
            ``lag_tau``, ``second_order``, ``velocity_saturation``,
            ``acceleration_saturation``, ``coulomb_friction``, ``stiction``,
            ``backlash``, ``gravity_sag``, ``quantisation``).
        params: parameter name -> values, one per joint (or one for all), SI units.
    """

    name: str = ""
    params: dict[str, list[float]] = field(default_factory=dict)


@dataclass
class PlantConfig:
    """The arm behind its position servo.

    Args:
        kind: ``arm`` -- the MultibodyPlant arm behind a PD servo (ArmPlant);
            ``lag`` -- the ideal first-order lag (LagPlant), for fast studies.
        tau: the servo's lag time constant (s), the arm's: the plant lags by
            it and the MPC (``command.kind: mpc``) compensates it. The only tau
            of a scenario (``rtvla.models.servo.lag.DEFAULT_TAU``).
        plant_step: MultibodyPlant time step (s), ``arm`` only; the servo
            period must be a multiple of it.
        fast_pole: the ArmPlant servo's second (fast) pole (rad/s).
        gravity_compensation: the ArmPlant servo adds gravity torques.
        effort_saturation: the ArmPlant servo's torques are clipped to the
            joints' effort limits.
        effects: effects the nominal servo lacks, fitted by ``rtvla gap``
            (empty: none; see ``EffectConfig``).
    """

    kind: str = "arm"
    tau: float = DEFAULT_TAU
    plant_step: float = 0.001
    fast_pole: float = 150.0
    gravity_compensation: bool = True
    effort_saturation: bool = True
    effects: list[EffectConfig] = field(default_factory=list)


@dataclass
class DelaysConfig:
    """Sensing delays (s); defaults: the paper's (DOS W1, RealSense D435, Airbot Play; docs/design.md).

    Args:
        t_camera: exposure to camera stamp.
        t_readout: camera stamp to arrival at the policy.
        t_proprio: how old a joint reading is when it is stamped.
    """

    t_camera: float = 0.055
    t_readout: float = 0.033
    t_proprio: float = 0.050


@dataclass
class CameraConfig:
    """Args:
    fps: frames per second.
    phase: time of the first exposure (s), in [0, 1/fps).
    """

    fps: float = 30.0
    phase: float = 0.0


@dataclass
class LatencyConfig:
    """Inference latency distribution (see ``InferenceLatency``), in seconds.

    ``kind: lognormal``: heavy-tailed, ``mean`` and ``spread`` those of the latency itself.
    ``kind: measured`` (with ``policy.kind: remote`` only; ``latency: measured``
    is short for it): the simulation waits for each real answer and charges its
    measured wall-clock round trip as the latency, so the episode depends on
    the machine and is not repeatable. Any other kind: the answer's content is
    used and its timing modelled."""

    kind: str = "uniform"
    mean: float = 0.05
    spread: float = 0.01
    minimum: float = 0.0


@dataclass
class PolicyConfig:
    """The chunk source.

    Args:
        kind: ``scripted`` -- follows a generated demonstration path exactly
            (no task); ``surrogate`` -- the surrogate VLA on the scenario's
            task (``rtvla.models.surrogate_vla``); ``remote`` -- a policy
            server speaking openpi's websocket protocol at ``url``
            (``rtvla.models.remote_policy``; with or without a task).
        url: ``ws://HOST:PORT`` of the server, ``remote`` only.
        timeout: ``remote`` only: wall-clock seconds to wait for one answer;
            none by then is an unanswered request (a policy timeout).
        horizon: H, waypoints per chunk (reference figure: 50).
        dt_demo: the demonstration step (s). 25 ms, so that the retimer's
            step bounds [8, 25] ms (docs/design.md, Reference figures) span 1x to 3x.
        latency: inference latency.
        perception_noise, memory, tail_drift: the surrogate VLA's parameters
            (``SurrogateVlaParams``: m, 0..1, rad/s^2).
        compensate_delays: pair each frame with the joint reading of its true
            exposure (from a history, using the scenario's delays as the
            calibration) instead of the newest reading (the baseline).
    """

    kind: str = "scripted"
    url: str = ""
    timeout: float = 10.0
    horizon: int = 50
    dt_demo: float = 0.025
    latency: LatencyConfig = field(default_factory=LatencyConfig)
    perception_noise: float = 0.0001
    memory: float = 0.3
    tail_drift: float = 0.002
    compensate_delays: bool = False


@dataclass
class DemoConfig:
    """The generated demonstration path (see ``generate_demo_path``).

    Args:
        kind: ``ramps`` or ``smooth``.
        amplitude: half-range of the random via points around the start (rad).
        move_time: duration of one move at 1x (s).
        dwell_time: pause between moves at 1x (s).
    """

    kind: str = "ramps"
    amplitude: float = 0.4
    move_time: float = 1.2
    dwell_time: float = 0.4


@dataclass
class SpeedConfig:
    """Args:
    factor: constant speed-up over the demonstration (1 = demonstration speed).
    transit_factor: with a task, > 0 runs its transit phases at this factor
        instead (a phase-scheduled baseline: ``SpeedAdapter(schedule=...)``
        from the demonstration's phase annotations); 0 = ``factor`` everywhere.
    kind: ``constant`` (``factor``, or the schedule) or ``learned``: a speed
        model decides each chunk's factor, times ``factor``
        (``rtvla.systems.server.speed_adapter``).
    model: ``learned``: the model file; empty = the one rtvla ships for the
        task (``rtvla.models.speed.load.shipped_model_path``).
    cap: the largest factor over the demonstration, whatever the model and a
        throttle (``throttle``) say (an absolute safety bound, e.g. 3 or 4).
    """

    factor: float = 1.0
    transit_factor: float = 0.0
    kind: str = "constant"
    model: str = ""
    cap: float = 4.0


@dataclass
class ThrottleConfig:
    """A throttle on the speed model's prediction (paper, section 5.2;
    ``rtvla.systems.server.speed_throttle``).

    Args:
        kind: ``""`` -- none; ``operator`` -- a simulated person watching the
            robot (``rtvla.systems.world.throttle_operator``, who needs a
            task); ``keyboard`` -- a person at this terminal
            (``rtvla.systems.world.keyboard_throttle``; needs
            ``realtime_rate`` > 0).
        bound: the throttle changes the speed by at most this factor either
            way relative to the model's prediction (> 1).
        reaction_mean, reaction_spread: the operator's reaction time (s):
            uniform in mean +- spread, drawn per decision (seeded by ``seed``).
        period: how often the operator (or the key reader) acts (s).
        lever: the operator's memory: one lever position in [-1, 1] per step
            of the task (``rtvla.models.operator.OperatorMemory``); empty =
            a person new to the task (all 0).
        lead: the operator's lead distance (m).
    """

    kind: str = ""
    bound: float = 1.5
    reaction_mean: float = 0.3
    reaction_spread: float = 0.1
    period: float = 0.02
    lever: list[float] = field(default_factory=list)
    lead: float = 0.02


@dataclass
class RetimerConfig:
    """The server's temporal retimer (see ``rtvla.models.retiming``).

    Args:
        method: a retiming method of ``rtvla.models.retiming.METHODS``:
            ``uniform`` (baseline), ``paper_qp``, ``accel_sqp``, ``toppra``.
        dt_min: shortest step (s); reference figure: 8 ms.
        dt_max: longest step (s); reference figure: 25 ms.
        v_max: joint velocity limits (rad/s), one per joint or one for all;
            empty = the arm's (3.14 joints 1-3, 6.28 joints 4-6; docs/design.md).
        a_max: joint acceleration limits (rad/s^2) (``toppra``'s limit,
            ``accel_sqp``'s unit), one per joint or one for all; empty =
            ``rtvla.models.retiming.DEFAULT_A_MAX``.
        lambda_acc: weight of the acceleration term; reference figure: 10.
        lambda_time: weight of the reference-speed term; reference figure: 1.
        lambda_jerk: weight of ``accel_sqp``'s jerk term (our addition).
        keep_duration: ``accel_sqp`` only: keep each chunk's total duration
            equal to the reference's.
        splice_aware: ``accel_sqp`` only: enter each chunk at the velocity of
            the chunk it is spliced into (see ``TemporalRetimer``).
    """

    method: str = "uniform"
    dt_min: float = 0.008
    dt_max: float = 0.025
    v_max: list[float] = field(default_factory=list)
    a_max: list[float] = field(default_factory=list)
    lambda_acc: float = 10.0
    lambda_time: float = 1.0
    lambda_jerk: float = 1.0
    keep_duration: bool = True
    splice_aware: bool = True

    def limits(self):
        """These fields as a ``rtvla.models.retiming.RetimingLimits``."""
        return RetimingLimits(dt_min=self.dt_min, dt_max=self.dt_max,
                              v_max=tuple(self.v_max) if self.v_max else DEFAULT_V_MAX,
                              a_max=tuple(self.a_max) if self.a_max else DEFAULT_A_MAX,
                              lambda_acc=self.lambda_acc, lambda_time=self.lambda_time,
                              lambda_jerk=self.lambda_jerk)

    def options(self) -> dict:
        """The rest, for ``TemporalRetimer(method, limits=self.limits(), **self.options())``."""
        out = {"splice_aware": self.splice_aware}
        if self.method == "accel_sqp":
            out["keep_duration"] = self.keep_duration
        return out


@dataclass
class ExecutorConfig:
    """The client's plan.

    Args:
        horizon: N, the controller's horizon in servo ticks (reference figure: 15).
        trigger_remaining: ask for a chunk when this much plan is left (s).
        execute_demo: also ask once this much demonstration time of the newest
            chunk has run (s; 0 = off): the execution horizon.
        predicted_latency: the client's estimate of request-to-chunk time (s).
        capacity: plan buffer in ticks; 0 sizes it from the slowest chunk.
        on_invalid_chunk: ``reject`` (keep the plan, record it) or ``raise``.
        mode: how chunks are executed (``rtvla.systems.client.chunk_executor``):
            ``rtc`` -- real-time chunking, the prefix that runs during
            inference is frozen and the chunk continues it (the method);
            ``naive`` -- asynchronous, a chunk replaces the plan when it
            arrives; ``sync`` -- wait for each chunk, holding still.
        deadline: a request unanswered for this long is a policy timeout
            (s; 0 = no deadline): the executor finishes its plan, holds, and
            the task fails with cause "policy timeout". It counts from the first
            unanswered request, pauses included: it is the longest silence or
            stall the client rides out (raise it to ride out longer ones).
        pause_after: pause when no chunk has come this long past the tick one was
            due and the plan is running out (s; 0 = never; the authors' client:
            0.2): brake to rest along the plan, ask again every ``pause_after``,
            resume from the rest point on the next answer (``rtvla.models.chunk_pause``).
        latency_estimate: ``fixed`` (plan with ``predicted_latency``) or
            ``online``: the ``latency_quantile`` of the last ``latency_window``
            measured round trips, the first request's excluded
            (``rtvla.models.latency_estimate``).
    """

    horizon: int = 15
    trigger_remaining: float = 0.25
    execute_demo: float = 0.25
    predicted_latency: float = 0.07
    capacity: int = 0
    on_invalid_chunk: str = "reject"
    mode: str = "rtc"
    deadline: float = 0.5
    pause_after: float = 0.2
    latency_estimate: str = "fixed"
    latency_quantile: float = 0.9
    latency_window: int = 20


@dataclass
class CommandConfig:
    """The command stage between the executor and the servo.

    Args:
        kind: ``reference`` -- the baseline, command = reference;
            ``mpc`` -- the lag-compensating MPC (``rtvla.systems.client.lag_mpc.LagMpc``).
        backend: the MPC's QP solver (``rtvla.models.mpc.controller.BACKENDS``):
            ``dense`` (default), ``osqp``, or ``acados`` (optional extra).
        horizon: the MPC's horizon M in servo ticks; 0 = the executor's N.
        solve_every: solve the QP every m-th tick (1 = every tick).
        lambda_cmd: weight of ``y - r`` (command near the reference).
        lambda_lag: weight of ``y - q`` (against pre-amplification).
        lambda_delta: weight of the command's first difference.
        lambda_delta2: weight of its second difference.
        lambda_terminal: weight of ``q_N - r_N``. (The defaults, and how
            they were chosen: ``rtvla.models.mpc.problem.MpcWeights``.)
        velocity_limit: v_max per joint (rad/s); empty = the arm's URDF limits.
        acceleration_limit: a_max per joint (rad/s^2); empty =
            ``rtvla.models.mpc.problem.DEFAULT_ACCELERATION``.
        deviation_limit: d_max per joint (rad); empty = ``plant.tau * v_max``.
        position_margin: the command's range is the joint range shrunk by this (rad).
        on_invalid_input: ``raise`` (stop with a ValueError naming the port)
            or ``hold`` (brake the command to rest) on a non-finite input.
        on_mpc_failure: the response to a tick whose solve fails
            (``faults.mpc_failure``): ``brake`` -- the braking rate-limited
            fallback (the authors' client) -- or ``plan`` -- the last solved
            plan's next command while it lasts (``LagMpc``).
    """

    kind: str = "reference"
    backend: str = "dense"
    horizon: int = 0
    solve_every: int = 1
    lambda_cmd: float = 0.02
    lambda_lag: float = 0.0
    lambda_delta: float = 1.0
    lambda_delta2: float = 20.0
    lambda_terminal: float = 10.0
    velocity_limit: list[float] = field(default_factory=list)
    acceleration_limit: list[float] = field(default_factory=list)
    deviation_limit: list[float] = field(default_factory=list)
    position_margin: float = 0.0
    on_invalid_input: str = "raise"
    on_mpc_failure: str = "brake"

    def mpc_limits(self, tau: float):
        """These fields as ``rtvla.models.mpc.problem.MpcLimits`` (the arm's defaults
        where empty) for an arm of lag ``tau`` (s, the scenario's ``plant.tau``)."""

        return MpcLimits.for_arm(tau=tau, velocity=self.velocity_limit or None,
                                 acceleration=self.acceleration_limit or None,
                                 deviation=self.deviation_limit or None, margin=self.position_margin)

    def mpc_weights(self):
        """These fields as ``rtvla.models.mpc.problem.MpcWeights``."""

        return MpcWeights(cmd=self.lambda_cmd, lag=self.lambda_lag, delta=self.lambda_delta,
                          delta2=self.lambda_delta2, terminal=self.lambda_terminal)

    def lag_mpc_args(self, tau: float) -> dict:
        """Keyword arguments of ``LagMpc`` from these fields, for an arm of lag
        ``tau`` (s, the scenario's ``plant.tau``: the MPC's model is the arm's);
        the caller adds ``num_joints, horizon, period, t_proprio,
        sample_period, initial_q``."""
        return dict(tau=tau, limits=self.mpc_limits(tau), weights=self.mpc_weights(), backend=self.backend,
                    solver_horizon=self.horizon or None, solve_every=self.solve_every,
                    on_invalid_input=self.on_invalid_input, on_mpc_failure=self.on_mpc_failure)


@dataclass
class TaskConfig:
    """The task the arm performs (``rtvla.models.tasks``).

    Args:
        name: a task name (``shirt_folding``, ``place_into_fixture``,
            ``pick_and_latch``), or empty for no task: the scripted policy
            then follows a generated demonstration path.
        time_limit_factor: the episode times out after this many times the
            demonstration's duration at the scenario's speed, plus 2 s.
        interventions: a failure (tolerance missed, contact too fast) is
            counted and the episode goes on from that phase's goal, as when
            a person steps in (``rtvla.systems.world.task_monitor``); false:
            the first failure ends the episode.
        intervention_time: what one intervention costs on the episode's
            clock (s; default ``rtvla.models.tasks.INTERVENTION_TIME``, which says why).
    """

    name: str = ""
    time_limit_factor: float = 1.5
    interventions: bool = False
    intervention_time: float = INTERVENTION_TIME


@dataclass
class Scenario:
    """One episode.

    Args:
        name: a label, written into the results.
        duration: simulated time (s).
        seed: seeds everything random (demonstration path, latencies).
        servo_period: h, the client's clock (s); ``rtvla.models.servo.lag.DEFAULT_SERVO_PERIOD``.
        initial_q: the arm's rest pose at t = 0 (rad); empty = the arm's home pose.
        realtime_rate: pace the simulation to the wall clock at this rate
            (1 = real time, Drake's ``Simulator.set_target_realtime_rate``);
            0 = as fast as it goes.
    """

    name: str = "default"
    duration: float = 10.0
    seed: int = 0
    servo_period: float = DEFAULT_SERVO_PERIOD
    initial_q: list[float] = field(default_factory=list)
    realtime_rate: float = 0.0
    plant: PlantConfig = field(default_factory=PlantConfig)
    delays: DelaysConfig = field(default_factory=DelaysConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    demo: DemoConfig = field(default_factory=DemoConfig)
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    retimer: RetimerConfig = field(default_factory=RetimerConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    command: CommandConfig = field(default_factory=CommandConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    throttle: ThrottleConfig = field(default_factory=ThrottleConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)


# ------------------------------------------------------------------ loading

def scenario_dir() -> Path:
    return Path(str(resources.files("rtvla.diagrams") / "scenarios"))


def scenario_names() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def load_scenario(name: str = "default", overrides: typing.Optional[str] = None) -> Scenario:
    """The named scenario (or a YAML file path), with YAML ``overrides`` applied, validated."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml"):
        if path.is_dir():
            raise ScenarioError(f"scenario file {name!r} is a folder, not a YAML file")
        if not path.is_file():
            raise ScenarioError(f"scenario file {name!r} does not exist")
    elif path.exists() or path.suffix or "/" in str(name) or "\\" in str(name):  # a path, not a name
        raise ScenarioError(f"scenario {name!r}: give a scenario name ({', '.join(scenario_names())}) or a "
                            f"scenario file ending in .yaml or .yml")
    else:
        path = scenario_dir() / f"{name}.yaml"
        if not path.is_file():
            raise ScenarioError(f"unknown scenario {name!r}; the named scenarios are: {', '.join(scenario_names())}")
    text = path.read_text()
    if not text.strip():
        raise ScenarioError(f"scenario file {str(path)!r} is empty")
    scenario = apply_overrides(Scenario(), text, source=str(path))
    if overrides:
        scenario = apply_overrides(scenario, overrides, source="override")
    validate(scenario)
    return scenario


def apply_overrides(scenario: Scenario, text: str, source: str = "override") -> Scenario:
    """``scenario`` with the YAML mapping ``text`` applied on top (not validated)."""
    try:
        data = yaml_load(data=text) if text.strip() else {}
    except Exception as e:  # the YAML parser's own message says where
        raise ScenarioError(f"{source}: not valid YAML: {e}") from None
    if not data:  # empty, only comments, or {}: nothing to apply
        return copy.deepcopy(scenario)
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a YAML mapping of scenario fields, got {type(data).__name__}")
    renamed = _retired_command_tau(scenario, data, source)
    if renamed and not data:
        return copy.deepcopy(scenario)
    if _check_keys(Scenario, data, "", source) or renamed:  # numbers written as 1e-3: load them as numbers
        text = yaml_dump(data)
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
    except Exception as e:
        raise ScenarioError(f"{source}: {e}") from None


def _retired_command_tau(scenario: Scenario, data: dict, source: str) -> bool:
    """``command.tau`` was the lag the MPC assumed, kept equal to ``plant.tau``
    by whoever wrote the file (a delays YAML of ``rtvla calibrate`` wrote
    both). The MPC now assumes the arm's ``plant.tau``; so an old file whose
    ``command.tau`` equals the ``plant.tau`` it ends up with means exactly
    what it meant before: the key is dropped with a note on stderr. Any
    other value asked for an MPC whose model differs from the arm, which is
    no longer a scenario: a ``ScenarioError`` says what to write instead.
    Returns whether ``data`` was changed."""
    command = data.get("command")
    if not isinstance(command, dict) or "tau" not in command:
        return False
    value = command["tau"]
    plant = data.get("plant")
    tau = plant.get("tau", scenario.plant.tau) if isinstance(plant, dict) else scenario.plant.tau
    if _as_number(value) != _as_number(tau):
        raise ScenarioError(f"{source}: command.tau is no longer a scenario field: the MPC compensates the arm's "
                            f"lag, plant.tau ({tau!r} here), not {value!r}; write plant: {{tau: {value}}} to set "
                            f"the arm's lag and the MPC's model together, or delete command.tau")
    del command["tau"]
    if not command:
        del data["command"]
    print(f"note: {source}: command.tau ({value}) is no longer a scenario field; the MPC uses plant.tau, which "
          f"is the same here: ignored (delete the line)", file=sys.stderr)
    return True


# YAML 1.1, which Drake's YAML reader follows, reads a number in exponent
# form as a number only with a dot and a signed exponent (1.0e-3, 1.0e+9):
# 1e-3, 5E2 or 1.0e9 are read as text. Where the schema wants a number, such
# text is taken as the number it spells (Python's float syntax, no nan/inf
# words: those are .nan/.inf in YAML).
_NUMBER_TEXT = re.compile(r"[-+]?(\d[\d_]*\.?[\d_]*|\.\d[\d_]*)([eE][-+]?\d+)?")


def _as_number(value):
    """``value``, or the float a number-spelling string in it stands for."""
    if isinstance(value, str) and _NUMBER_TEXT.fullmatch(value.strip()):
        try:
            return float(value.strip())
        except ValueError:  # e.g. "1__0": not Python's syntax either, left as text (an error below)
            pass
    return value


def _number_list(values: list) -> tuple[list, bool]:
    out = [_as_number(v) for v in values]
    return out, any(a is not b for a, b in zip(out, values))


def _check_keys(schema, data: dict, prefix: str, source: str) -> bool:
    """Raise a ``ScenarioError`` naming the first key of ``data`` that
    ``schema`` does not have or whose value has the wrong type. Numbers
    written as text YAML 1.1 does not read as numbers (``1e-3``) are turned
    into numbers in place; returns whether any was."""
    hints = typing.get_type_hints(schema)
    names = [f.name for f in dataclasses.fields(schema)]
    changed = False
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in names:
            raise ScenarioError(f"{source}: unknown key {where!r}; valid keys"
                                f"{' under ' + repr(prefix[:-1]) if prefix else ''}: {', '.join(names)}")
        t = hints[key]
        if dataclasses.is_dataclass(t) and isinstance(value, str) and "kind" in {f.name for f in dataclasses.fields(t)}:
            data[key] = value = {"kind": value}  # `latency: measured` is short for `latency: {kind: measured}`
            changed = True
        if dataclasses.is_dataclass(t):
            if not isinstance(value, dict):
                raise ScenarioError(f"{source}: {where} must be a mapping, got {value!r}")
            changed |= _check_keys(t, value, where + ".", source)
        elif t is bool:
            if not isinstance(value, bool):
                raise ScenarioError(f"{source}: {where} must be true or false, got {value!r}")
        elif t is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ScenarioError(f"{source}: {where} must be an integer, got {value!r}")
        elif t is float:
            number = _as_number(value)
            if isinstance(number, bool) or not isinstance(number, (int, float)):
                raise ScenarioError(f"{source}: {where} must be a number, got {value!r}")
            if number is not value:
                data[key], changed = number, True
        elif t is str:
            if not isinstance(value, str):
                raise ScenarioError(f"{source}: {where} must be a string, got {value!r}")
        elif typing.get_origin(t) is list and dataclasses.is_dataclass(typing.get_args(t)[0]):
            if not isinstance(value, list):
                raise ScenarioError(f"{source}: {where} must be a list of mappings, got {value!r}")
            for i, item in enumerate(value):
                if not isinstance(item, dict):
                    raise ScenarioError(f"{source}: {where}[{i}] must be a mapping, got {item!r}")
                changed |= _check_keys(typing.get_args(t)[0], item, f"{where}[{i}].", source)
        elif typing.get_origin(t) is dict:
            if isinstance(value, dict) and all(isinstance(v, list) for v in value.values()):
                for name, values in value.items():
                    value[name], more = _number_list(values)
                    changed |= more
            if not isinstance(value, dict) or not all(
                    isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                    for v in value.values()):
                raise ScenarioError(f"{source}: {where} must map names to lists of numbers, got {value!r}")
        elif typing.get_origin(t) is list and typing.get_args(t) == (str,):
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ScenarioError(f"{source}: {where} must be a list of strings, got {value!r}")
        elif typing.get_origin(t) is list:
            if isinstance(value, list):
                data[key], more = _number_list(value)
                changed |= more
                value = data[key]
            if not isinstance(value, list) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ScenarioError(f"{source}: {where} must be a list of numbers, got {value!r}")
    return changed


def dump_scenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


# --------------------------------------------------------------- validation
#
# The checks the stages' constructors make on the same values are the shared
# ones of ``rtvla.models.arguments`` (and the stages' own option lists), here
# named by the field's dotted path, so that a bad value is refused before the
# run with the field's name rather than by a constructor in the middle of
# building the diagram.

def _require(ok: bool, field_name: str, message: str, value) -> None:
    if not ok:
        raise ScenarioError(f"scenario.{field_name} {message}, got {value!r}")


def _shared(check, s, path: str, *args) -> None:
    """``check(value, "scenario.<path>", *args)`` of ``rtvla.models.arguments``, as a ``ScenarioError``."""
    try:
        check(_get(s, path), f"scenario.{path}", *args)
    except ValueError as e:
        raise ScenarioError(str(e)) from None


def _positive(s, *paths: str) -> None:
    for path in paths:
        _shared(positive_finite, s, path, "")


def _nonnegative(s, *paths: str) -> None:
    for path in paths:
        _shared(nonnegative_finite, s, path, "")


def _one_of(s, path: str, options) -> None:
    _shared(one_of, s, path, list(options))


def _get(s, path: str):
    for part in path.split("."):
        s = getattr(s, part)
    return s


def validate(s: Scenario, num_joints: typing.Optional[int] = None) -> None:
    """Raise ``ScenarioError`` naming the first field that cannot be used."""
    _positive(s, "duration", "servo_period", "plant.tau", "plant.plant_step", "plant.fast_pole",
              "camera.fps", "policy.dt_demo", "speed.factor", "demo.amplitude", "demo.move_time")
    _nonnegative(s, "delays.t_camera", "delays.t_readout", "delays.t_proprio", "policy.latency.mean",
                 "policy.latency.spread", "policy.latency.minimum", "executor.trigger_remaining",
                 "executor.predicted_latency", "demo.dwell_time", "executor.execute_demo", "executor.deadline",
                 "executor.pause_after")
    _require(0 <= s.camera.phase < 1.0 / s.camera.fps, "camera.phase", "must be in [0, 1/fps)", s.camera.phase)
    _require(s.seed >= 0, "seed", "must be >= 0", s.seed)
    _require(s.policy.horizon >= 2, "policy.horizon", "(H) must be >= 2", s.policy.horizon)
    _require(s.executor.horizon >= 1, "executor.horizon", "(N) must be >= 1", s.executor.horizon)
    _require(s.executor.capacity == 0 or s.executor.capacity >= 2, "executor.capacity",
             "must be 0 (automatic) or >= 2 ticks", s.executor.capacity)
    _one_of(s, "plant.kind", ("arm", "lag"))
    _validate_policy(s)
    _validate_speed(s)
    _validate_retimer(s, num_joints)
    _one_of(s, "executor.on_invalid_chunk", ON_INVALID_CHUNK)
    _one_of(s, "executor.mode", EXECUTOR_MODES)
    _one_of(s, "executor.latency_estimate", ESTIMATES)
    _require(0 < s.executor.latency_quantile <= 1, "executor.latency_quantile", "must be in (0, 1]",
             s.executor.latency_quantile)
    _require(s.executor.latency_window >= 1, "executor.latency_window", "must be >= 1 round trips",
             s.executor.latency_window)
    _validate_command(s, num_joints)
    if s.plant.kind == "arm":
        r = s.servo_period / s.plant.plant_step
        _require(abs(r - round(r)) < 1e-6 and round(r) >= 1, "servo_period",
                 f"must be a whole multiple of plant.plant_step ({s.plant.plant_step} s)", s.servo_period)
    if num_joints is not None and s.initial_q:
        _require(len(s.initial_q) == num_joints, "initial_q", f"must have {num_joints} entries (or be empty)",
                 s.initial_q)
    _require(all(math.isfinite(x) for x in s.initial_q), "initial_q", "must be finite", s.initial_q)
    _validate_effects(s, num_joints)
    try:
        validate_faults(s)
    except ValueError as e:
        raise ScenarioError(str(e)) from None



# The largest speed.factor / transit_factor a scenario takes. Far beyond any
# arm (the retimer's step bounds allow dt_demo / dt_min, about 3x), it keeps
# the demonstration path, generated for duration x factor, bounded: 1e9 hung
# its generation with the run at 0 %.
MAX_SPEED_FACTOR = 100.0


def _validate_speed(s: Scenario) -> None:
    """The speed model, its cap, the throttle and the wall-clock pace."""
    for p in ("speed.factor", "speed.transit_factor"):
        _require(_get(s, p) <= MAX_SPEED_FACTOR, p, f"must be at most {MAX_SPEED_FACTOR:g} (times the "
                 f"demonstration's speed)", _get(s, p))
    _nonnegative(s, "task.intervention_time", "realtime_rate")
    _one_of(s, "throttle.kind", ("", "operator", "keyboard"))
    _require(math.isfinite(s.throttle.bound) and s.throttle.bound > 1, "throttle.bound",
             "must be a finite number > 1", s.throttle.bound)
    _positive(s, "throttle.period")
    _nonnegative(s, "throttle.reaction_spread", "throttle.lead")
    _require(s.throttle.reaction_spread < s.throttle.reaction_mean, "throttle.reaction_spread",
             f"must be below throttle.reaction_mean ({s.throttle.reaction_mean} s)", s.throttle.reaction_spread)
    _require(s.throttle.kind != "operator" or bool(s.task.name), "throttle.kind",
             "'operator' needs a task (the person watches its steps)", s.throttle.kind)
    _require(s.throttle.kind != "keyboard" or s.realtime_rate > 0, "throttle.kind",
             "'keyboard' needs realtime_rate > 0 (a person drives at the wall clock's pace)", s.throttle.kind)
    _require(all(math.isfinite(x) and -1 <= x <= 1 for x in s.throttle.lever), "throttle.lever",
             "entries must be in [-1, 1]", s.throttle.lever)
    if s.throttle.lever and s.task.name:
        n_steps = len(tasks()[s.task.name].phases)
        _require(len(s.throttle.lever) == n_steps, "throttle.lever",
                 f"must have one entry per step of task {s.task.name!r} ({n_steps}), or none", s.throttle.lever)
    _one_of(s, "speed.kind", ("constant", "learned"))
    _positive(s, "speed.cap")
    if s.speed.kind == "learned":
        _require(s.speed.transit_factor == 0, "speed.transit_factor", "must be 0 with speed.kind learned",
                 s.speed.transit_factor)
        _require(bool(s.speed.model) or bool(s.task.name), "speed.model",
                 "must name a model file without a task (rtvla ships one per task)", s.speed.model)


def _validate_policy(s: Scenario) -> None:
    """The task, the policy and its demonstration."""
    _one_of(s, "policy.kind", ("scripted", "surrogate", "remote"))
    _one_of(s, "task.name", [""] + sorted(tasks()))
    _positive(s, "task.time_limit_factor")
    _nonnegative(s, "speed.transit_factor")
    _require(s.speed.transit_factor == 0 or bool(s.task.name), "speed.transit_factor",
             "needs a task (its phases say where transit is)", s.speed.transit_factor)
    _require(s.policy.kind == "remote" or (s.policy.kind == "surrogate") == bool(s.task.name), "policy.kind",
             "must be 'surrogate' with a task and 'scripted' without one (or 'remote')", s.policy.kind)
    if s.policy.kind == "remote":
        _require(bool(re.fullmatch(r"wss?://[^\s/]+(/\S*)?", s.policy.url)), "policy.url",
                 "must be ws://HOST:PORT for policy.kind remote", s.policy.url)
        _positive(s, "policy.timeout")
    else:
        _require(not s.policy.url, "policy.url", "is for policy.kind remote only", s.policy.url)
    _nonnegative(s, "policy.perception_noise", "policy.tail_drift")
    _require(0 <= s.policy.memory < 1, "policy.memory", "must be in [0, 1)", s.policy.memory)
    _one_of(s, "policy.latency.kind", ("constant", "uniform", "normal", "lognormal", "measured"))
    _require(s.policy.latency.kind != "lognormal" or s.policy.latency.mean > 0, "policy.latency.mean",
             "must be > 0 s for a lognormal latency", s.policy.latency.mean)
    _require(s.policy.latency.kind != "measured" or s.policy.kind == "remote", "policy.latency.kind",
             "'measured' needs policy.kind remote (a real answer to time)", s.policy.latency.kind)
    if s.policy.latency.kind == "uniform":
        _require(s.policy.latency.spread <= s.policy.latency.mean, "policy.latency.spread",
                 "must not exceed policy.latency.mean for a uniform latency", s.policy.latency.spread)
    _one_of(s, "demo.kind", DEMO_KINDS)


def _validate_retimer(s: Scenario, num_joints: typing.Optional[int]) -> None:
    _one_of(s, "retimer.method", sorted(RETIMING_METHODS))
    _positive(s, "retimer.dt_min", "retimer.dt_max")
    _require(s.retimer.dt_min <= s.retimer.dt_max, "retimer.dt_min",
             f"must not exceed retimer.dt_max ({s.retimer.dt_max} s)", s.retimer.dt_min)
    _nonnegative(s, "retimer.lambda_acc", "retimer.lambda_time", "retimer.lambda_jerk")
    _require(s.retimer.lambda_acc > 0 or s.retimer.lambda_time > 0, "retimer.lambda_time",
             "and retimer.lambda_acc must not both be 0", s.retimer.lambda_time)
    for p in ("retimer.v_max", "retimer.a_max"):
        v = _get(s, p)
        _require(all(math.isfinite(x) and x > 0 for x in v), p, "entries must be finite numbers > 0", v)
        if num_joints is not None:
            _require(len(v) in (0, 1, num_joints), p, f"must have 0 (default), 1 or {num_joints} entries", v)


def _validate_command(s: Scenario, num_joints: typing.Optional[int]) -> None:
    _one_of(s, "command.kind", ("reference", "mpc"))
    _one_of(s, "command.backend", ("dense", "osqp", "acados"))
    if s.command.kind == "mpc" and s.command.backend == "acados":
        if not acados_backend.installed():  # before the run, not as an ImportError inside it
            raise ScenarioError(f"scenario.command.backend is 'acados', but {acados_backend.install_hint()}")
    _one_of(s, "command.on_invalid_input", ("raise", "hold"))
    _one_of(s, "command.on_mpc_failure", ("brake", "plan"))
    _nonnegative(s, "command.lambda_cmd", "command.lambda_lag", "command.lambda_delta", "command.lambda_delta2",
                 "command.lambda_terminal", "command.position_margin")
    _require(s.command.horizon >= 0, "command.horizon", "must be 0 (the executor's horizon) or >= 1",
             s.command.horizon)
    _require(s.command.solve_every >= 1, "command.solve_every", "must be >= 1", s.command.solve_every)
    for p in ("command.velocity_limit", "command.acceleration_limit", "command.deviation_limit"):
        v = _get(s, p)
        _require(all(math.isfinite(x) and x > 0 for x in v), p, "must be finite numbers > 0", v)
        if num_joints is not None:
            _require(len(v) in (0, num_joints), p, f"must have {num_joints} entries (or be empty)", v)


def _validate_effects(s: Scenario, num_joints: typing.Optional[int]) -> None:
    """plant.effects: known names, their parameters, 1 or n finite values each."""
    if not s.plant.effects:
        return
    names = [e.name for e in s.plant.effects]
    for i, name in enumerate(names):
        _require(names.index(name) == i, f"plant.effects[{i}].name", "appears twice", name)
    n = num_joints or max([len(v) for e in s.plant.effects for v in e.params.values()] + [1])
    for i, e in enumerate(s.plant.effects):
        try:
            check_effects({e.name: e.params}, n, where=f"scenario.plant.effects[{i}]")
        except ValueError as err:
            raise ScenarioError(str(err)) from None
    try:
        check_effects({e.name: e.params for e in s.plant.effects}, n, where="scenario.plant.effects")
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    shift = reading_shift({e.name: e.params for e in s.plant.effects}, s.servo_period)
    _require(shift <= s.delays.t_proprio + 1e-12, "plant.effects", f"has a dead_time shorter than "
             f"-delays.t_proprio ({s.delays.t_proprio} s): a reading cannot come before its stamp",
             [e.params for e in s.plant.effects if e.name == "dead_time"])
