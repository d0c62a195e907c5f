"""The calibration rigs' diagrams: the rigs filmed by a ``DelayedCamera``.

- ``build_led_rig``: ``LedStrip`` -> ``DelayedCamera``.
- ``build_sway_rig``: ``SampledSine`` -> plant (the lag plant at a fine step,
  or the arm) -> ``ProprioSensor``, all three into ``SwayRig`` ->
  ``DelayedCamera`` (the fast camera), with loggers of the command and of the
  reading every servo period.

``rtvla.analysis.calibration.harness`` runs them and adds the recording's
imperfections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from rtvla.models import arm
from rtvla.systems.plant.arm_plant import add_arm_plant
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.plant.ports import PlantPorts
from rtvla.systems.rigs.led_strip import LedStrip, LedStripLayout
from rtvla.systems.rigs.sampled_sine import SampledSine
from rtvla.systems.rigs.sway_rig import SwayRig, SwayRigLayout
from rtvla.systems.sensing.delayed_camera import DelayedCamera
from rtvla.systems.sensing.proprio_sensor import SensorPorts, add_proprio_sensor


def build_led_rig(layout: LedStripLayout, fps: float, t_camera: float, t_readout: float, phase: float,
                  time_offset=None) -> tuple[Diagram, DelayedCamera]:
    """The LED strip filmed by ``DelayedCamera(fps, t_camera, t_readout, phase)``;
    returns the diagram and its camera."""
    b = DiagramBuilder()
    strip = b.AddSystem(LedStrip(layout, time_offset))
    size = layout.shape[0] * layout.shape[1]
    cam = b.AddSystem(DelayedCamera(size, fps, t_camera, t_readout, phase))
    b.Connect(strip.get_output_port(), cam.GetInputPort("world"))
    return b.Build(), cam


@dataclass(frozen=True)
class SwayRigDiagram:
    """``build_sway_rig``'s diagram and handles.

    Attributes:
        diagram; plant, sensor: their ports; rig: the ``SwayRig``; camera;
        log_command, log_reading: ``VectorLogSink`` s of the command and of
        the reading; num_joints; plant_step (s); q0: the sway's centre pose (rad).
    """

    diagram: Diagram
    plant: PlantPorts
    sensor: SensorPorts
    rig: SwayRig
    camera: DelayedCamera
    log_command: VectorLogSink
    log_reading: VectorLogSink
    num_joints: int
    plant_step: float
    q0: np.ndarray

    def set_initial_state(self, root_context) -> None:
        """The arm (and the sensor's history) at rest at the sway's centre."""
        self.sensor.set_initial_q(root_context, self.q0)
        self.plant.set_initial_q(root_context, self.q0)


def _sway_plant(plant: str, plant_step: float) -> tuple[int, float, np.ndarray]:
    """(n, plant step, rest pose) of the swaying plant."""
    if plant == "lag":
        return 1, plant_step or 1e-4, np.zeros(1)
    if plant == "arm":
        return arm.NUM_JOINTS, plant_step or 1e-3, np.array(arm.HOME_Q)
    raise ValueError(f"simulate_sway: plant must be 'lag' or 'arm', got {plant!r}")


def build_sway_rig(plant: str, tau: float, servo_period: float, plant_step: float, t_proprio: float,
                   joint: int, amplitude: float, frequency: float, time_phase: float, display_latency: float,
                   layout: SwayRigLayout, fps: float, t_camera: float, t_readout: float, camera_phase: float,
                   time_offset=None) -> SwayRigDiagram:
    """The sway rig (module docstring). ``plant``: ``lag`` (the lag plant at
    ``plant_step``, default 0.1 ms, one joint) or ``arm`` (default 1 ms);
    ``plant_step`` 0 = that default; ``joint``: the swaying joint (``lag``: 0)."""
    n, step, q0 = _sway_plant(plant, plant_step)
    h = servo_period
    j = joint if plant == "arm" else 0
    amp = np.zeros(n)
    amp[j] = amplitude
    b = DiagramBuilder()
    src = b.AddSystem(SampledSine(q0, amp, frequency, h, time_phase))
    if plant == "lag":
        ports = add_lag_plant(b, 1, tau, step)
    else:
        ports = add_arm_plant(b, tau=tau, period=h, plant_step=step)
    sensor = add_proprio_sensor(b, n, step, h, t_proprio, q0, name="proprio")
    rig = b.AddSystem(SwayRig(n, j, h, frequency, display_latency, float(q0[j]), amplitude, time_phase,
                              layout=layout, time_offset=time_offset))
    cam = b.AddSystem(DelayedCamera(int(np.prod(rig.shape)), fps, t_camera, t_readout, camera_phase))
    b.Connect(src.get_output_port(), ports.command)
    b.Connect(ports.q, sensor.q_true)
    b.Connect(src.get_output_port(), rig.GetInputPort("command"))
    b.Connect(sensor.reading, rig.GetInputPort("reading"))
    b.Connect(ports.q, rig.GetInputPort("q_true"))
    if time_offset is not None:
        b.Connect(ports.v, rig.GetInputPort("v_true"))
    b.Connect(rig.GetOutputPort("image"), cam.GetInputPort("world"))
    log_cmd = b.AddSystem(VectorLogSink(n, h))
    log_rep = b.AddSystem(VectorLogSink(1 + n, h))
    b.Connect(src.get_output_port(), log_cmd.get_input_port())
    b.Connect(sensor.reading, log_rep.get_input_port())
    return SwayRigDiagram(b.Build(), ports, sensor, rig, cam, log_cmd, log_rep, n, step, q0)
