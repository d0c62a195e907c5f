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

from rtvla.diagrams.scenario import Scenario, ScenarioError, validate
from rtvla.diagrams.throttle_wiring import add_throttle
from rtvla.models import arm
from rtvla.models.demo_path import generate_demo_path
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.scripted_policy import ScriptedPathPolicy
from rtvla.models.surrogate_vla import SurrogateVla, SurrogateVlaParams
from rtvla.models.tasks import get_task
from rtvla.systems.plant.arm_plant import ArmPlant
from rtvla.systems.server.async_policy import AsyncPolicy, InferenceLatency
from rtvla.systems.client.chunk_executor import ChunkExecutor
from rtvla.systems.sensing.delayed_camera import DelayedCamera
from rtvla.systems.client.lag_mpc import LagMpc
from rtvla.systems.plant.lag_plant import LagPlant
from rtvla.systems.sensing.proprio_sensor import ProprioSensor
from rtvla.systems.client.reference_command import ReferenceCommand
from rtvla.systems.plant.servo_effects import PlantWithEffects
from rtvla.systems.server.speed_adapter import SpeedAdapter
from rtvla.systems.stage_wiring import concatenate, split
from rtvla.systems.world.task_monitor import TaskMonitor
from rtvla.systems.server.temporal_retimer import TemporalRetimer


@dataclass
class ClosedLoop:
    """A built closed-loop diagram and handles to its systems.

    Attributes:
        scenario: the scenario it was built from.
        diagram: the Drake diagram.
        plant, sensor, camera, policy, adapter, retimer, executor, command: the stages.
        monitor: the ``TaskMonitor`` (None without a task).
        objects: the episode's true object positions (empty without a task).
        recorders: the command-input loggers of ``build(record_command_inputs=True)``.
            The primitive ones (plant, sensor, command) are built into the
            loop's diagram (their ``.diagram`` is a stand-in, see
            ``rtvla.systems.stage_wiring``): evaluate one of their ports with
            the context of the leaf that owns it,
            ``port.Eval(port.get_system().GetMyContextFromRoot(root))``.
        logger: the one ``VectorLogSink`` that records every vector signal.
        columns: the logger's column names, in order.
        initial_q: the arm's rest pose at t = 0.
    """

    scenario: Scenario
    diagram: Diagram
    plant: object
    sensor: ProprioSensor
    camera: DelayedCamera
    policy: AsyncPolicy
    adapter: SpeedAdapter
    retimer: TemporalRetimer
    executor: ChunkExecutor
    command: ReferenceCommand
    logger: VectorLogSink
    columns: list[str]
    initial_q: np.ndarray
    monitor: object = None
    objects: dict = None
    recorders: list = None

    def set_initial_state(self, root_context, q=None) -> None:
        """Put every stage of ``root_context`` at rest at ``q`` (default: the
        scenario's initial pose). Call on every new or reset context: Drake's
        primitives inside the plant and sensor start at zero otherwise."""
        q = self.initial_q if q is None else np.asarray(q, dtype=float)
        for system in (self.plant, self.sensor, self.executor, self.command):
            if hasattr(system, "set_initial_q"):  # the baseline command stage has no state
                q_system = q
                if system is self.sensor and hasattr(self.plant, "effects"):
                    # The sensor has read the arm through the fitted effects
                    # (quantisation, sag, ...) since before t = 0.
                    q_system = self.plant.effects.rest_reading(q)
                system.set_initial_q(system.GetMyMutableContextFromRoot(root_context), q_system)


def _indexed(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


def plan_capacity(s: Scenario) -> int:
    """Plan buffer ticks for the scenario: the slowest chunk (with 2x headroom
    for retimers that stretch steps) plus the prefix still to run on arrival."""
    if s.executor.capacity:
        return s.executor.capacity
    chunk = (s.policy.horizon - 1) * s.policy.dt_demo * max(1.0, 1.0 / s.speed.factor)
    worst_latency = s.policy.latency.mean + 4 * s.policy.latency.spread
    seconds = 2 * chunk + s.executor.trigger_remaining + 2 * max(worst_latency, s.executor.predicted_latency)
    return int(math.ceil(seconds / s.servo_period)) + 8


def build(s: Scenario, record_command_inputs: bool = False) -> ClosedLoop:
    """Wire the closed loop for scenario ``s`` (validated first).

    ``record_command_inputs``: also log the command stage's two inputs (the
    executor's whole reference horizon and the joint reading) every tick, as
    the stage sees them, into ``ClosedLoop.recorders`` (for replaying them,
    e.g. to time MPC back-ends on the same problems)."""
    n = arm.NUM_JOINTS
    validate(s, num_joints=n)
    h = s.servo_period
    q0 = np.asarray(s.initial_q, dtype=float) if s.initial_q else arm.HOME_Q.copy()
    limits = arm.joint_limits()
    if np.any(q0 < limits.lower) or np.any(q0 > limits.upper):
        raise ScenarioError(f"scenario.initial_q {q0.tolist()} is outside the arm's joint limits "
                            f"(lower {limits.lower.tolist()}, upper {limits.upper.tolist()})")

    b = DiagramBuilder()
    # The primitive stages (plant, sensor, command) are built straight into
    # this builder (``builder=b``): their leaves join the loop's diagram as
    # "plant/...", "proprio/...", "command/..." rather than as nested
    # diagrams, each of which costs ~2 us per simulator step (see
    # rtvla.systems.stage_wiring) -- four steps per servo tick with ArmPlant.
    if s.plant.kind == "arm":
        plant = ArmPlant(tau=s.plant.tau, period=h, plant_step=s.plant.plant_step, initial_q=q0,
                         fast_pole=s.plant.fast_pole, gravity_compensation=s.plant.gravity_compensation,
                         effort_saturation=s.plant.effort_saturation, builder=b, name="plant")
        sample_period = s.plant.plant_step
    else:
        plant = LagPlant(n, tau=s.plant.tau, period=h, initial_q=q0, builder=b, name="plant")
        sample_period = h
    t_proprio = s.delays.t_proprio
    if s.plant.effects:  # effects fitted by `rtvla gap` (issue 7): around the plant, same ports
        plant = PlantWithEffects(b, plant, {e.name: e.params for e in s.plant.effects}, s.plant.tau, h,
                                 sample_period, q0)
        t_proprio -= plant.reading_shift
    sensor = ProprioSensor(n, sample_period, h, t_proprio, q0, builder=b, name="proprio")
    task = get_task(s.task.name) if s.task.name else None
    objects = task.sample_objects(s.seed) if task else {}
    # The world the camera films: the arm's joints, then the task's objects.
    object_vector = np.concatenate([objects[o] for o in task.object_names]) if task else np.zeros(0)
    camera = b.AddNamedSystem("camera", DelayedCamera(n + object_vector.size, s.camera.fps, s.delays.t_camera,
                                                       s.delays.t_readout, s.camera.phase))
    if task:
        kin = ToolKinematics()
        model = SurrogateVla(task, q0, s.policy.horizon, s.policy.dt_demo,
                             SurrogateVlaParams(s.policy.perception_noise, s.policy.memory, s.policy.tail_drift),
                             seed=s.seed, kinematics=kin)
    else:
        path = generate_demo_path(s.seed, q0, duration=s.duration * s.speed.factor + s.policy.horizon * s.policy.dt_demo,
                                  amplitude=s.demo.amplitude, move_time=s.demo.move_time,
                                  dwell_time=s.demo.dwell_time, kind=s.demo.kind,
                                  lower=limits.lower, upper=limits.upper)
        model = ScriptedPathPolicy(path, s.policy.horizon, s.policy.dt_demo)
    lat = s.policy.latency
    align = (dict(t_camera=s.delays.t_camera, t_readout=s.delays.t_readout, t_proprio=s.delays.t_proprio,
                  fps=s.camera.fps) if s.policy.compensate_delays else None)
    policy = b.AddNamedSystem("policy", AsyncPolicy(
        model, h, InferenceLatency(lat.kind, lat.mean, lat.spread, lat.minimum), seed=s.seed,
        align_readings=align))
    schedule = None
    if task and s.speed.transit_factor > 0:
        schedule = task.speed_schedule(transit=s.speed.transit_factor, other=s.speed.factor)
    speed_model = None
    if s.speed.kind == "learned":
        # Here, not at the top: it imports torch (~1.5 s), which no other run needs.
        from rtvla.models.speed.load import load_speed_model, shipped_model_path

        speed_model = load_speed_model(s.speed.model or shipped_model_path(task.name))
    adapter = b.AddNamedSystem("speed_adapter", SpeedAdapter(s.speed.factor, schedule=schedule, model=speed_model,
                                                             cap=s.speed.cap, kinematics=kin if task else None))
    retimer = b.AddNamedSystem("retimer", TemporalRetimer(s.retimer.method, limits=s.retimer.limits(),
                                                          **s.retimer.options()))
    executor = b.AddNamedSystem("executor", ChunkExecutor(
        n, h, s.executor.horizon, plan_capacity(s), s.executor.trigger_remaining,
        s.executor.predicted_latency, q0, s.executor.on_invalid_chunk, s.executor.execute_demo,
        mode=s.executor.mode, deadline=s.executor.deadline or math.inf,
        position_limits=(limits.lower, limits.upper)))
    if s.command.kind == "mpc":
        command = b.AddNamedSystem("command", LagMpc(n, s.executor.horizon, h, t_proprio=s.delays.t_proprio,
                                                     sample_period=sample_period, initial_q=q0,
                                                     **s.command.lag_mpc_args()))
    else:
        command = ReferenceCommand(n, s.executor.horizon, builder=b, name="command")

    # Plant and sensing.
    b.Connect(plant.GetOutputPort("q_read" if s.plant.effects else "q"), sensor.GetInputPort("q_true"))
    if task:
        objs = b.AddNamedSystem("objects", ConstantVectorSource(object_vector))
        world = b.AddNamedSystem("world", concatenate([n, object_vector.size]))
        b.Connect(plant.GetOutputPort("q"), world.get_input_port(0))
        b.Connect(objs.get_output_port(), world.get_input_port(1))
        b.Connect(world.get_output_port(), camera.GetInputPort("world"))
        time_limit = s.task.time_limit_factor * task.demo_time / s.speed.factor + 2.0
        monitor = b.AddNamedSystem("monitor", TaskMonitor(task, objects, h, time_limit, kinematics=kin,
                                                          interventions=s.task.interventions))
        b.Connect(plant.GetOutputPort("q"), monitor.GetInputPort("q"))
        b.Connect(plant.GetOutputPort("v"), monitor.GetInputPort("v"))
        fields = ChunkExecutor.STATUS_FIELDS
        i_s, i_to = fields.index("s"), fields.index("policy_timeout")
        assert i_s < i_to
        pick = b.AddNamedSystem("executor_status_split", split(
            [i_s, 1, i_to - i_s - 1, 1, executor.GetOutputPort("status").size() - i_to - 1],
            ["before", "s", "between", "policy_timeout", "after"]))
        b.Connect(executor.GetOutputPort("status"), pick.get_input_port())
        b.Connect(pick.GetOutputPort("s"), monitor.GetInputPort("progress"))
        b.Connect(pick.GetOutputPort("policy_timeout"), monitor.GetInputPort("policy_timeout"))
    else:
        monitor = None
        b.Connect(plant.GetOutputPort("q"), camera.GetInputPort("world"))
    # Server.
    b.Connect(camera.GetOutputPort("frame"), policy.GetInputPort("frame"))
    b.Connect(sensor.GetOutputPort("reading"), policy.GetInputPort("joint_reading"))
    b.Connect(executor.GetOutputPort("request"), policy.GetInputPort("request"))
    b.Connect(policy.GetOutputPort("chunk"), adapter.GetInputPort("chunk"))
    b.Connect(policy.GetOutputPort("chunk"), retimer.GetInputPort("chunk"))
    speed_factors, throttle = adapter.GetOutputPort("speed_factors"), None
    if s.throttle.kind:  # a person's throttle on the adapter's factors, under speed.cap
        speed_factors, throttle = add_throttle(b, s, task, objects, plant.GetOutputPort("q"),
                                               pick.GetOutputPort("s") if task else None, speed_factors,
                                               kin if task else None)
    b.Connect(speed_factors, retimer.GetInputPort("speed_factors"))
    # Client.
    b.Connect(retimer.GetOutputPort("timed_chunk"), executor.GetInputPort("timed_chunk"))
    b.Connect(policy.GetOutputPort("chunk_id"), executor.GetInputPort("chunk_id"))
    b.Connect(executor.GetOutputPort("reference"), command.GetInputPort("reference"))
    b.Connect(sensor.GetOutputPort("reading"), command.GetInputPort("joint_reading"))
    b.Connect(command.GetOutputPort("command"), plant.GetInputPort("command"))

    # One logger for every vector signal: a C++ Selector that stacks them and a
    # VectorLogSink; no Python callback per logged tick. (``concatenate``, not
    # a Multiplexer, whose output a change of time alone invalidates; for the
    # logger alone the difference was within measurement noise.)
    signals = [
        (plant.GetOutputPort("q"), _indexed("plant.q", n)),
        (plant.GetOutputPort("v"), _indexed("plant.v", n)),
        (command.GetOutputPort("command"), _indexed("command.y", n)),
        (executor.GetOutputPort("status"),
         [f"executor.{f}" for f in ChunkExecutor.STATUS_FIELDS] + _indexed("executor.reference", n)),
        (executor.GetOutputPort("request"),
         ["executor.request.request_id", "executor.request.t_request", "executor.request.t_start",
          "executor.request.s_start"] + _indexed("executor.request.q_start", n)),
        (sensor.GetOutputPort("reading"), ["proprio.stamp"] + _indexed("proprio.q", n)),
        (policy.GetOutputPort("status"), [f"policy.{f}" for f in AsyncPolicy.STATUS_FIELDS]),
        (camera.GetOutputPort("last_capture"),
         ["camera.index", "camera.t_exposure", "camera.stamp", "camera.t_available"]
         + _indexed("camera.content", camera.world_size)),
    ]
    if s.command.kind == "mpc":
        signals.append((command.GetOutputPort("status"), [f"command.{f}" for f in LagMpc.STATUS_FIELDS]
                        + _indexed("command.code", n) + _indexed("command.q_estimate", n)))
    if monitor is not None:
        signals.append((monitor.GetOutputPort("status"), [f"monitor.{f}" for f in TaskMonitor.STATUS_FIELDS]))
    if throttle is not None:
        signals.append((throttle, ["throttle.value"]))
    mux = b.AddNamedSystem("log_mux", concatenate([port.size() for port, _ in signals]))
    columns: list[str] = []
    for i, (port, names) in enumerate(signals):
        assert port.size() == len(names), names[0]
        b.Connect(port, mux.get_input_port(i))
        columns += names
    if len(set(columns)) != len(columns):
        raise AssertionError(f"duplicate log columns: {sorted(c for c in columns if columns.count(c) > 1)}")
    logger = b.AddNamedSystem("logger", VectorLogSink(mux.get_output_port().size(), h))
    b.Connect(mux.get_output_port(), logger.get_input_port())

    recorders = []
    if record_command_inputs:
        for name, port in (("reference", executor.GetOutputPort("reference")),
                           ("joint_reading", sensor.GetOutputPort("reading"))):
            rec = b.AddNamedSystem(f"record_{name}", VectorLogSink(port.size(), h))
            b.Connect(port, rec.get_input_port())
            recorders.append(rec)

    diagram = b.Build()
    diagram.set_name("rtvla_closed_loop")
    return ClosedLoop(scenario=s, diagram=diagram, plant=plant, sensor=sensor, camera=camera,
                      policy=policy, adapter=adapter, retimer=retimer, executor=executor,
                      command=command, logger=logger, columns=columns, initial_q=q0, monitor=monitor,
                      objects=objects, recorders=recorders)


@dataclass
class EpisodeResult:
    """What one episode produced.

    Attributes:
        scenario: the resolved scenario.
        log: one row per servo tick (see ``rtvla.diagrams.logs``).
        chunks: one row per waypoint of every chunk the executor received.
        frames: one row per camera exposure.
        summary: headline figures (see ``rtvla.analysis.summary``).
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


def run(s: Scenario, progress: Callable[[float], None] | None = None) -> EpisodeResult:
    """Build and simulate one episode of scenario ``s``; return its logs."""
    from rtvla.analysis.summary import summarize
    from rtvla.diagrams.logs import chunk_table, frame_table, log_frame

    loop = build(s)
    sim, wall = simulate(loop, progress)
    context = sim.get_context()
    log = log_frame(loop, context)
    splices = loop.executor.splice_log(loop.executor.GetMyContextFromRoot(context))
    chunks = chunk_table(splices)
    frames = frame_table(log)
    records = loop.monitor.intervention_records(loop.monitor.GetMyContextFromRoot(context)) if loop.monitor else None
    summary = summarize(log, chunks, s, wall_time=wall, interventions=records)
    return EpisodeResult(scenario=s, log=log, chunks=chunks, frames=frames, summary=summary, wall_time=wall,
                         splices=splices)
