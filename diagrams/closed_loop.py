r"""The closed loop: every stage of the deployment stack in one Drake diagram.

::

       server (policy side)                       client (robot side)
  +------------------------------------+    +------------------------------------+
  | AsyncPolicy --> SpeedAdapter -->   |    | ChunkExecutor --> command stage -->|
  |   ^  ^   \----------------->       |    |   ^    | request      |            |
  |   |  |          TemporalRetimer ---+--->+---'    |              v            |
  |   |  +--------------------------------<---------'         plant (servo+arm)  |
  |   |  joint reading <-- ProprioSensor <------------------------ q             |
  |   frame <------------- DelayedCamera <------------------------ world         |
  +------------------------------------+    +------------------------------------+

``build(scenario)`` wires it and returns the diagram with handles to its
systems; ``run(scenario)`` simulates one episode and returns its logs
(``EpisodeResult``). Tests call ``run``; the CLI is a thin layer on top.
``build`` is a sequence of ``add_*`` calls, one per sub-assembly (the plant
path, the sensor, the server, the executor, the command stage, the world,
the logger), each adding its leaves to the one builder.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from rtvla.diagrams.chunk_models import chunk_model, latency as policy_latency, server_faults
from rtvla.diagrams.fault_wiring import (add_frame_guard, add_reading_faults, camera_faults, held_frame_age,
                                        held_reading_ticks)
from rtvla.diagrams.logs import chunk_table, frame_table, log_frame, policy_failures
from rtvla.diagrams.plant_path import add_plant_path
from rtvla.diagrams.scenario import Scenario, ScenarioError, validate
from rtvla.diagrams.summary import summarize
from rtvla.diagrams.throttle_wiring import add_throttle
from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.chunk_pause import PauseSettings
from rtvla.models.faults import FaultEvent, fault_counts, faults_before
from rtvla.models.inference_latency import InferenceLatency
from rtvla.models.latency_estimate import LatencyEstimate
from rtvla.models.tasks import get_task
from rtvla.systems.client.chunk_executor import ChunkExecutor
from rtvla.systems.client.lag_mpc import LagMpc
from rtvla.systems.client.reference_command import CommandPorts, add_reference_command
from rtvla.systems.plant.ports import PlantPorts
from rtvla.systems.plumbing import concatenate, split
from rtvla.systems.sensing.delayed_camera import DelayedCamera
from rtvla.systems.sensing.proprio_sensor import SensorPorts, add_proprio_sensor
from rtvla.systems.server.async_policy import AsyncPolicy
from rtvla.systems.server.speed_adapter import SpeedAdapter
from rtvla.systems.server.temporal_retimer import TemporalRetimer
from rtvla.systems.world.task_monitor import TaskMonitor


@dataclass
class ClosedLoop:
    """A built closed-loop diagram and handles to its systems.

    Attributes:
        scenario: the scenario it was built from.
        diagram: the Drake diagram.
        plant, sensor, command: the ports of the stages made of Drake's
            primitives (``PlantPorts``, ``SensorPorts``, ``CommandPorts``);
            their leaves are the loop's own (``"plant/..."``,
            ``"proprio/..."``, ``"command/..."``), so a port is evaluated in
            the context of the leaf that owns it,
            ``port.Eval(port.get_system().GetMyContextFromRoot(root))``.
        camera, policy, adapter, retimer, executor: the stages (leaves).
        mpc: the ``LagMpc`` command stage (None with the baseline command).
        monitor: the ``TaskMonitor`` (None without a task).
        objects: the episode's true object positions (empty without a task).
        recorders: the command-input loggers of ``build(record_command_inputs=True)``.
        logger: the one ``VectorLogSink`` that records every vector signal.
        columns: the logger's column names, in order.
        initial_q: the arm's rest pose at t = 0.
    """

    scenario: Scenario
    diagram: Diagram
    plant: PlantPorts
    sensor: SensorPorts
    camera: DelayedCamera
    policy: AsyncPolicy
    adapter: SpeedAdapter
    retimer: TemporalRetimer
    executor: ChunkExecutor
    command: CommandPorts
    logger: VectorLogSink
    columns: list[str]
    initial_q: np.ndarray
    mpc: LagMpc = None
    monitor: TaskMonitor = None
    objects: dict = None
    recorders: list = None

    def set_initial_state(self, root_context, q=None) -> None:
        """Put every stage of ``root_context`` at rest at ``q`` (default: the
        scenario's initial pose). Call on every new or reset context: Drake's
        primitives inside the plant and sensor start at zero otherwise."""
        q = self.initial_q if q is None else np.asarray(q, dtype=float)
        self.plant.set_initial_q(root_context, q)
        # The sensor has read the arm through the fitted effects (quantisation,
        # sag, ...) since before t = 0.
        self.sensor.set_initial_q(root_context, self.plant.reading_at_rest(q))
        for leaf in (self.executor, self.mpc):
            if leaf is not None:
                leaf.set_initial_q(leaf.GetMyMutableContextFromRoot(root_context), q)


@dataclass(frozen=True)
class _World:
    """What the camera films and the policy acts on: the task (None: a
    scripted path), its objects' true positions, the tool kinematics."""

    task: object
    objects: dict
    object_vector: np.ndarray
    kinematics: ToolKinematics


@dataclass(frozen=True)
class _Server:
    policy: AsyncPolicy
    adapter: SpeedAdapter
    retimer: TemporalRetimer


def _indexed(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


def plan_capacity(s: Scenario) -> int:
    """Plan buffer ticks for the scenario: the slowest chunk (with 2x headroom
    for retimers that stretch steps) plus the prefix still to run on arrival."""
    if s.executor.capacity:
        return s.executor.capacity
    chunk = (s.policy.horizon - 1) * s.policy.dt_demo * max(1.0, 1.0 / s.speed.factor)
    worst_latency = s.policy.latency.mean + 4 * s.policy.latency.spread
    if s.policy.latency.kind == "lognormal":  # its tail, and a stall the online estimate may learn
        worst_latency = InferenceLatency("lognormal", s.policy.latency.mean, s.policy.latency.spread,
                                         s.policy.latency.minimum).worst()
    if s.executor.latency_estimate == "online" and s.faults.inference_stall.rate > 0:
        worst_latency += s.faults.inference_stall.duration[1]
    seconds = 2 * chunk + s.executor.trigger_remaining + 2 * max(worst_latency, s.executor.predicted_latency)
    return int(math.ceil(seconds / s.servo_period)) + 8


def initial_pose(s: Scenario) -> np.ndarray:
    """The arm's rest pose at t = 0: ``s.initial_q`` or the home pose; a
    ``ScenarioError`` if it is outside the joint limits."""
    q0 = np.asarray(s.initial_q, dtype=float) if s.initial_q else arm.HOME_Q.copy()
    limits = arm.joint_limits()
    if np.any(q0 < limits.lower) or np.any(q0 > limits.upper):
        raise ScenarioError(f"scenario.initial_q {q0.tolist()} is outside the arm's joint limits "
                            f"(lower {limits.lower.tolist()}, upper {limits.upper.tolist()})")
    return q0


def _world(s: Scenario) -> _World:
    task = get_task(s.task.name) if s.task.name else None
    objects = task.sample_objects(s.seed) if task else {}
    # The world the camera films: the arm's joints, then the task's objects.
    object_vector = np.concatenate([objects[o] for o in task.object_names]) if task else np.zeros(0)
    return _World(task, objects, object_vector, ToolKinematics() if task else None)


def add_server(b: DiagramBuilder, s: Scenario, model, task, kinematics=None) -> _Server:
    """The server side: the policy, the speed adapter and the retimer, wired
    policy -> adapter and policy -> retimer (the frame, the joint reading, the
    request and the speed factors into the retimer, which a throttle may
    come between, are the caller's to connect: ``connect_speed``)."""
    align = (dict(t_camera=s.delays.t_camera, t_readout=s.delays.t_readout, t_proprio=s.delays.t_proprio,
                  fps=s.camera.fps, **held_frame_age(s)) if s.policy.compensate_delays else None)
    policy = b.AddNamedSystem("policy", AsyncPolicy(
        model, s.servo_period, policy_latency(s, model), seed=s.seed,
        align_readings=align, faults=server_faults(s)))
    schedule = None
    if task and s.speed.transit_factor > 0:
        schedule = task.speed_schedule(transit=s.speed.transit_factor, other=s.speed.factor)
    speed_model = None
    if s.speed.kind == "learned":
        # Here, not at the top: it imports torch (seconds), which only a
        # learned-speed run needs (docs/design.md, Layout).
        from rtvla.models.speed.load import load_speed_model, shipped_model_path

        speed_model = load_speed_model(s.speed.model or shipped_model_path(task.name))
    adapter = b.AddNamedSystem("speed_adapter", SpeedAdapter(s.speed.factor, schedule=schedule, model=speed_model,
                                                             cap=s.speed.cap, kinematics=kinematics))
    retimer = b.AddNamedSystem("retimer", TemporalRetimer(s.retimer.method, limits=s.retimer.limits(),
                                                          **s.retimer.options()))
    b.Connect(policy.GetOutputPort("chunk"), adapter.GetInputPort("chunk"))
    b.Connect(policy.GetOutputPort("chunk"), retimer.GetInputPort("chunk"))
    return _Server(policy, adapter, retimer)


def connect_speed(b: DiagramBuilder, s: Scenario, server: _Server, world: _World, plant: PlantPorts, progress):
    """The speed adapter's factors into the retimer, through the scenario's
    throttle if it has one (a person's throttle on the factors, under
    ``speed.cap``); returns the throttle's port (None without one)."""
    speed_factors, throttle = server.adapter.GetOutputPort("speed_factors"), None
    if s.throttle.kind:
        speed_factors, throttle = add_throttle(b, s, world.task, world.objects, plant.q, progress, speed_factors,
                                               world.kinematics)
    b.Connect(speed_factors, server.retimer.GetInputPort("speed_factors"))
    return throttle


def add_executor(b: DiagramBuilder, s: Scenario, q0) -> ChunkExecutor:
    limits = arm.joint_limits()
    return b.AddNamedSystem("executor", ChunkExecutor(
        arm.NUM_JOINTS, s.servo_period, s.executor.horizon, plan_capacity(s), s.executor.trigger_remaining,
        s.executor.predicted_latency, q0, s.executor.on_invalid_chunk, s.executor.execute_demo,
        mode=s.executor.mode, deadline=s.executor.deadline or math.inf,
        position_limits=(limits.lower, limits.upper), chunk_horizon=s.policy.horizon,
        pause=PauseSettings(s.executor.pause_after, tuple(s.command.mpc_limits(s.plant.tau).acceleration)),
        latency_estimate=LatencyEstimate(s.executor.latency_estimate, s.executor.latency_quantile,
                                         int(s.executor.latency_window))))


def add_command(b: DiagramBuilder, s: Scenario, q0, sample_period: float) -> tuple[CommandPorts, LagMpc]:
    """The command stage: the lag-compensating MPC (returned too) or the baseline (None)."""
    n = arm.NUM_JOINTS
    if s.command.kind != "mpc":
        return add_reference_command(b, n, s.executor.horizon, name="command"), None
    mpc = b.AddNamedSystem("command", LagMpc(n, s.executor.horizon, s.servo_period, t_proprio=s.delays.t_proprio,
                                             sample_period=sample_period, initial_q=q0,
                                             held_readings=held_reading_ticks(s),
                                             failure_rate=s.faults.mpc_failure.rate,
                                             failure_kind=s.faults.mpc_failure.kind, seed=s.seed,
                                             **s.command.lag_mpc_args(s.plant.tau)))
    return CommandPorts(reference=mpc.GetInputPort("reference"), joint_reading=mpc.GetInputPort("joint_reading"),
                        command=mpc.GetOutputPort("command")), mpc


def add_world(b: DiagramBuilder, s: Scenario, world: _World, plant: PlantPorts, camera: DelayedCamera,
              executor: ChunkExecutor) -> tuple[TaskMonitor, object]:
    """What the camera films (the arm, and the task's objects), and the task
    monitor fed by the arm and the executor; returns the monitor and the
    plan's progress port (the executor's ``s``), both None without a task."""
    task, n = world.task, arm.NUM_JOINTS
    if not task:
        b.Connect(plant.q, camera.GetInputPort("world"))
        return None, None
    objs = b.AddNamedSystem("objects", ConstantVectorSource(world.object_vector))
    scene = b.AddNamedSystem("world", concatenate([n, world.object_vector.size]))
    b.Connect(plant.q, scene.get_input_port(0))
    b.Connect(objs.get_output_port(), scene.get_input_port(1))
    b.Connect(scene.get_output_port(), camera.GetInputPort("world"))
    time_limit = s.task.time_limit_factor * task.demo_time / s.speed.factor + 2.0
    monitor = b.AddNamedSystem("monitor", TaskMonitor(task, world.objects, s.servo_period, time_limit,
                                                      kinematics=world.kinematics,
                                                      interventions=s.task.interventions))
    b.Connect(plant.q, monitor.GetInputPort("q"))
    b.Connect(plant.v, monitor.GetInputPort("v"))
    fields = ChunkExecutor.STATUS_FIELDS
    i_s, i_to = fields.index("s"), fields.index("policy_timeout")
    assert i_s < i_to
    pick = b.AddNamedSystem("executor_status_split", split(
        [i_s, 1, i_to - i_s - 1, 1, executor.GetOutputPort("status").size() - i_to - 1],
        ["before", "s", "between", "policy_timeout", "after"]))
    b.Connect(executor.GetOutputPort("status"), pick.get_input_port())
    b.Connect(pick.GetOutputPort("s"), monitor.GetInputPort("progress"))
    b.Connect(pick.GetOutputPort("policy_timeout"), monitor.GetInputPort("policy_timeout"))
    return monitor, pick.GetOutputPort("s")


def _log_signals(plant: PlantPorts, sensor: SensorPorts, camera, server: _Server, executor, command, mpc,
                 monitor, throttle=None) -> list:
    """(port, column names) of every logged vector signal, in log order."""
    n = arm.NUM_JOINTS
    signals = [
        (plant.q, _indexed("plant.q", n)),
        (plant.v, _indexed("plant.v", n)),
        (command.command, _indexed("command.y", n)),
        (executor.GetOutputPort("status"),
         [f"executor.{f}" for f in ChunkExecutor.STATUS_FIELDS] + _indexed("executor.reference", n)),
        (executor.GetOutputPort("request"),
         ["executor.request.request_id", "executor.request.t_request", "executor.request.t_start",
          "executor.request.s_start"] + _indexed("executor.request.q_start", n)),
        (sensor.reading, ["proprio.stamp"] + _indexed("proprio.q", n)),
        (server.policy.GetOutputPort("status"), [f"policy.{f}" for f in AsyncPolicy.STATUS_FIELDS]),
        (camera.GetOutputPort("last_capture"),
         ["camera.index", "camera.t_exposure", "camera.stamp", "camera.t_available"]
         + _indexed("camera.content", camera.world_size)),
    ]
    if camera.faults is not None:
        signals.append((camera.GetOutputPort("faults"), ["camera.fault", "camera.n_dropped", "camera.n_frozen"]))
    if mpc is not None:
        signals.append((mpc.GetOutputPort("status"), [f"command.{f}" for f in LagMpc.STATUS_FIELDS]
                        + _indexed("command.code", n) + _indexed("command.q_estimate", n)))
    if monitor is not None:
        signals.append((monitor.GetOutputPort("status"), [f"monitor.{f}" for f in TaskMonitor.STATUS_FIELDS]))
    if throttle is not None:
        signals.append((throttle, ["throttle.value"]))
    return signals


def add_logger(b: DiagramBuilder, signals: list, period: float) -> tuple[VectorLogSink, list[str]]:
    """One logger for every vector signal: a C++ Selector that stacks them and
    a VectorLogSink; no Python callback per logged tick. (``concatenate``,
    not a Multiplexer, whose output a change of time alone invalidates; for
    the logger alone the difference was within measurement noise.)"""
    mux = b.AddNamedSystem("log_mux", concatenate([port.size() for port, _ in signals]))
    columns: list[str] = []
    for i, (port, names) in enumerate(signals):
        assert port.size() == len(names), names[0]
        b.Connect(port, mux.get_input_port(i))
        columns += names
    if len(set(columns)) != len(columns):
        raise AssertionError(f"duplicate log columns: {sorted(c for c in columns if columns.count(c) > 1)}")
    logger = b.AddNamedSystem("logger", VectorLogSink(mux.get_output_port().size(), period))
    b.Connect(mux.get_output_port(), logger.get_input_port())
    return logger, columns


def add_recorders(b: DiagramBuilder, ports: dict, period: float) -> list:
    """A ``VectorLogSink`` named ``"record_<name>"`` on each of ``ports``."""
    recorders = []
    for name, port in ports.items():
        rec = b.AddNamedSystem(f"record_{name}", VectorLogSink(port.size(), period))
        b.Connect(port, rec.get_input_port())
        recorders.append(rec)
    return recorders


def build(s: Scenario, record_command_inputs: bool = False) -> ClosedLoop:
    """Wire the closed loop for scenario ``s`` (validated first).

    ``record_command_inputs``: also log the command stage's two inputs (the
    executor's whole reference horizon and the joint reading) every tick, as
    the stage sees them, into ``ClosedLoop.recorders`` (for replaying them,
    e.g. to time MPC back-ends on the same problems)."""
    n, h = arm.NUM_JOINTS, s.servo_period
    validate(s, num_joints=n)
    q0 = initial_pose(s)
    b = DiagramBuilder()
    # Every stage adds its leaves to this one builder (no nested diagram: each
    # would cost a walk of its own on every simulator step, four per servo
    # tick with the arm's 1 ms plant step).
    plant, sample_period = add_plant_path(b, s, q0)
    sensor = add_proprio_sensor(b, n, sample_period, h, s.delays.t_proprio - plant.reading_shift, q0,
                                name="proprio")
    world = _world(s)
    camera = b.AddNamedSystem("camera", DelayedCamera(n + world.object_vector.size, s.camera.fps,
                                                       s.delays.t_camera, s.delays.t_readout, s.camera.phase,
                                                       faults=camera_faults(s)))
    server = add_server(b, s, chunk_model(s, q0, world.kinematics), world.task, world.kinematics)
    executor = add_executor(b, s, q0)
    command, mpc = add_command(b, s, q0, sample_period)
    sensor = add_reading_faults(b, s, sensor, command.command, n)  # itself when those faults are off

    b.Connect(plant.q_read, sensor.q_true)
    monitor, progress = add_world(b, s, world, plant, camera, executor)
    throttle = connect_speed(b, s, server, world, plant, progress)
    # Server inputs, the seam, and the client.
    b.Connect(add_frame_guard(b, s, camera.GetOutputPort("frame")), server.policy.GetInputPort("frame"))
    b.Connect(sensor.reading, server.policy.GetInputPort("joint_reading"))
    b.Connect(executor.GetOutputPort("request"), server.policy.GetInputPort("request"))
    b.Connect(server.retimer.GetOutputPort("timed_chunk"), executor.GetInputPort("timed_chunk"))
    b.Connect(server.policy.GetOutputPort("chunk_id"), executor.GetInputPort("chunk_id"))
    b.Connect(executor.GetOutputPort("reference"), command.reference)
    b.Connect(sensor.reading, command.joint_reading)
    b.Connect(command.command, plant.command)

    logger, columns = add_logger(b, _log_signals(plant, sensor, camera, server, executor, command, mpc, monitor,
                                                throttle), h)
    recorders = add_recorders(b, {"reference": executor.GetOutputPort("reference"),
                                  "joint_reading": sensor.reading} if record_command_inputs else {}, h)
    diagram = b.Build()
    diagram.set_name("rtvla_closed_loop")
    return ClosedLoop(scenario=s, diagram=diagram, plant=plant, sensor=sensor, camera=camera,
                      policy=server.policy, adapter=server.adapter, retimer=server.retimer, executor=executor,
                      command=command, mpc=mpc, logger=logger, columns=columns, initial_q=q0, monitor=monitor,
                      objects=world.objects, recorders=recorders)


@dataclass
class EpisodeResult:
    """What one episode produced.

    Attributes:
        scenario: the resolved scenario.
        log: one row per servo tick (see ``rtvla.diagrams.logs``).
        chunks: one row per waypoint of every chunk the executor received.
        frames: one row per camera exposure.
        summary: headline figures (see ``rtvla.diagrams.summary``).
        wall_time: seconds of computer time the simulation took.
        splices: the executor's records of every chunk received (``splice_log``).
    """

    scenario: Scenario
    log: "object"
    chunks: "object"
    frames: "object"
    summary: dict
    wall_time: float
    splices: list = None


def simulate(loop: ClosedLoop, progress: Callable[[float], None] | None = None,
             progress_step: float = 0.5) -> tuple[Simulator, float]:
    """Run ``loop`` for its scenario's duration from its default state.

    With a task, the episode ends early (at the next ``progress_step``) once
    the monitor has judged it. Returns the simulator (which owns the final context: keep it alive while
    reading the context) and the wall time (s). ``progress(t)`` is called
    every ``progress_step`` simulated seconds.
    """
    sim = Simulator(loop.diagram)
    loop.set_initial_state(sim.get_mutable_context())
    if loop.scenario.realtime_rate > 0:  # paced to the wall clock (a person at the throttle)
        sim.set_target_realtime_rate(loop.scenario.realtime_rate)
    t_end = loop.scenario.duration
    start = _time.perf_counter()
    sim.Initialize()
    t = 0.0
    monitor = loop.monitor
    monitor_ctx = monitor.GetMyContextFromRoot(sim.get_context()) if monitor is not None else None
    while t < t_end - 1e-12:
        t = min(t_end, t + progress_step)
        sim.AdvanceTo(t)
        if progress is not None:
            progress(t)
        if monitor_ctx is not None and monitor.GetOutputPort("status").Eval(monitor_ctx)[0] != 0:
            break  # the task succeeded or failed: the episode is over
    wall = _time.perf_counter() - start
    return sim, wall


def fault_events(loop: ClosedLoop, root_context) -> list[FaultEvent]:
    """Every fault injected in the episode, in time order: from each system of
    the diagram that records them (``fault_events(context)``, ``rtvla.models.faults``)."""
    events = []
    for system in loop.diagram.GetSystems():
        if hasattr(system, "fault_events"):
            events += system.fault_events(system.GetMyContextFromRoot(root_context))
    return sorted(events, key=lambda e: (e.t_start, e.name))


def fault_summary(events: list[FaultEvent], summary: dict) -> dict:
    """The summary's fault keys: ``n_faults``, ``faults`` ("name:count; ..."),
    and ``failure_faults``: the faults active shortly before the episode's
    first failure (``faults_before``), "" without a failure or a fault."""
    counts = fault_counts(events)
    records = summary.get("interventions") or []
    t_fail = records[0]["time"] if records else summary.get("failure_time", float("nan"))
    return {"n_faults": len(events),
            "faults": "; ".join(f"{k}:{n}" for k, n in counts.items()),
            "failure_faults": ", ".join(faults_before(events, t_fail))}


def run(s: Scenario, progress: Callable[[float], None] | None = None) -> EpisodeResult:
    """Build and simulate one episode of scenario ``s``; return its logs."""
    loop = build(s)
    try:
        sim, wall = simulate(loop, progress)
    finally:
        if hasattr(loop.policy.model, "close"):  # a remote policy's connection
            loop.policy.model.close()
    context = sim.get_context()
    log = log_frame(loop, context)
    splices = loop.executor.splice_log(loop.executor.GetMyContextFromRoot(context))
    chunks = policy_failures(chunk_table(splices), loop.policy.failures)
    frames = frame_table(log)
    records = loop.monitor.intervention_records(loop.monitor.GetMyContextFromRoot(context)) if loop.monitor else None
    summary = summarize(log, chunks, s, wall_time=wall, interventions=records)
    summary |= fault_summary(fault_events(loop, context), summary)
    # The executor's pauses (rtvla.models.chunk_pause): how many, and how long the plan was paused.
    summary["n_pauses"] = int(log["executor.n_pauses"].iloc[-1]) if len(log) else 0
    summary["time_paused"] = float(log["executor.paused"].sum() * s.servo_period) if len(log) else 0.0
    if loop.policy.failures:
        summary["policy_failures"] = "; ".join(f"request {f['request_id']} at t = {f['t']:.3f} s: {f['kind']}: "
                                               f"{f['reason']}" for f in loop.policy.failures)
    return EpisodeResult(scenario=s, log=log, chunks=chunks, frames=frames, summary=summary, wall_time=wall,
                         splices=splices)
