"""The scenario's plant path (plant, and the fitted servo effects around it),
and the small diagrams built from it outside the closed loop.

- ``add_plant_path``: the plant a scenario names (``plant.kind``), wrapped in
  ``ServoEffects`` when it has ``plant.effects``, added to a builder.
- ``build_command_replay``: that path (on the lag plant) driven by a given
  command sequence, with loggers of the encoder's reading and of the link
  (``rtvla gap`` re-simulates a measured log with it).
- ``build_arm_alone``: the arm plant alone on a constant command (benchmarks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Gain, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from rtvla.diagrams.fault_wiring import effort_windows
from rtvla.diagrams.scenario import Scenario
from rtvla.models import arm
from rtvla.systems.plant.arm_plant import add_arm_plant
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.plant.ports import PlantPorts
from rtvla.systems.plant.with_effects import add_effort_windows, add_servo_effects


def add_plant_path(builder: DiagramBuilder, s: Scenario, q0, num_joints: int = arm.NUM_JOINTS,
                   kind: str | None = None, name: str = "plant") -> tuple[PlantPorts, float]:
    """Add ``s``'s plant (``kind`` overrides ``s.plant.kind``), with its
    ``plant.effects`` around it; returns its ports and its output step (s)."""
    h = s.servo_period
    # The effort_saturation fault's windows (none when off); only a closed loop's plant has them.
    windows = effort_windows(s) if kind is None else []
    scale = s.faults.effort_saturation.scale
    if (kind or s.plant.kind) == "arm":
        plant = add_arm_plant(builder, tau=s.plant.tau, period=h, plant_step=s.plant.plant_step, initial_q=q0,
                              fast_pole=s.plant.fast_pole, gravity_compensation=s.plant.gravity_compensation,
                              effort_saturation=s.plant.effort_saturation, name=name, effort_windows=windows,
                              effort_scale=scale)
        sample_period = s.plant.plant_step
    else:
        plant = add_lag_plant(builder, num_joints, tau=s.plant.tau, period=h, initial_q=q0, name=name)
        sample_period = h
        if windows:
            plant = add_effort_windows(builder, plant, windows, scale, s.plant.tau, h, q0, name=name)
    if s.plant.effects:  # effects fitted by `rtvla gap`: around the plant, same ports
        plant = add_servo_effects(builder, plant, {e.name: e.params for e in s.plant.effects}, s.plant.tau, h,
                                  sample_period, q0, name=name)
    return plant, sample_period


@dataclass(frozen=True)
class CommandReplay:
    """``build_command_replay``'s diagram and handles.

    Attributes:
        diagram: the diagram. plant: its plant path's ports.
        read_log, link_log: ``VectorLogSink`` s of ``q_read`` and ``q``, every servo period.
    """

    diagram: Diagram
    plant: PlantPorts
    read_log: VectorLogSink
    link_log: VectorLogSink


def build_command_replay(s: Scenario, q0, y_grid: np.ndarray) -> CommandReplay:
    """``s``'s plant path on the lag plant (the model the gap is measured
    against) driven by the commands ``y_grid`` (K, n), held on the servo grid
    as the servo samples them (``y[k]`` on ``[k h, (k + 1) h)``, Drake's clock
    starting at 0); both positions logged every servo period."""
    h = s.servo_period
    K, n = y_grid.shape
    b = DiagramBuilder()
    plant, _ = add_plant_path(b, s, q0, num_joints=n, kind="lag")
    times = h * np.arange(K + 1)
    y = np.vstack([y_grid, y_grid[-1:]])
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, y.T)))
    b.Connect(src.get_output_port(), plant.command)
    logs = []
    for port in (plant.q_read, plant.q):
        sink = b.AddSystem(VectorLogSink(n, h))
        b.Connect(port, sink.get_input_port())
        logs.append(sink)
    return CommandReplay(b.Build(), plant, logs[0], logs[1])


def build_arm_alone(period: float, q_command, leaves: int = 0, tau: float = 0.15,
                    plant_step: float = 0.001) -> Diagram:
    """The arm plant (at rest at ``HOME_Q``) alone on the constant command
    ``q_command``, plus ``leaves`` C++ ``Gain`` s on its q."""
    b = DiagramBuilder()
    q0 = arm.HOME_Q.copy()
    plant = add_arm_plant(b, tau=tau, period=period, plant_step=plant_step, initial_q=q0, name="plant")
    src = b.AddSystem(ConstantVectorSource(np.asarray(q_command, dtype=float)))
    b.Connect(src.get_output_port(), plant.command)
    for _ in range(leaves):
        g = b.AddSystem(Gain(1.0, q0.size))
        b.Connect(plant.q, g.get_input_port())
    return b.Build()
