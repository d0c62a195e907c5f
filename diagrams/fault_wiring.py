"""The sensing and arm faults' leaves, wired into the closed loop only when on.

With every one of these faults off nothing here adds a leaf, so the diagram
and its logs are exactly those without faults. (The faults and their
responses: ``rtvla.diagrams.scenario_faults`` and the README's fault table.)

- ``camera_faults``: the ``DelayedCamera``'s frame drops and freezes.
- ``add_frame_guard``: the server's frozen-frame check between camera and policy.
- ``add_reading_faults``: reading drops and stale repeats after the sensor,
  and the stale-reading check (``ReadingGuard``) before the consumers.
- ``effort_windows``: the ``effort_saturation`` fault's windows.
"""

from __future__ import annotations

import dataclasses

from pydrake.systems.framework import DiagramBuilder, OutputPort

from rtvla.diagrams.scenario import Scenario
from rtvla.models.faults import fault_windows
from rtvla.systems.sensing.delayed_camera import CameraFaults
from rtvla.systems.sensing.proprio_sensor import SensorPorts
from rtvla.systems.sensing.reading_faults import ReadingFaults
from rtvla.systems.sensing.reading_guard import READING_HOLD_TICKS, ReadingGuard
from rtvla.systems.server.frame_guard import FrameGuard

# Seconds of joint readings the policy keeps beyond the frame delays when
# frames may be dropped: a newest frame older than that is paired with the
# oldest reading kept (at a drop rate of 0.5, 30 fps, a 1 s gap is 2^-30 likely).
HELD_FRAME_AGE = 1.0


def _frames_faulted(s: Scenario) -> bool:
    return s.faults.camera_drop.rate > 0 or s.faults.camera_freeze.rate > 0


def _readings_faulted(s: Scenario) -> bool:
    return s.faults.reading_drop.rate > 0 or s.faults.reading_stale.rate > 0


def camera_faults(s: Scenario) -> CameraFaults | None:
    if not _frames_faulted(s):
        return None
    f = s.faults
    return CameraFaults(seed=s.seed, drop_rate=f.camera_drop.rate, freeze_rate=f.camera_freeze.rate)


def add_frame_guard(b: DiagramBuilder, s: Scenario, frame: OutputPort) -> OutputPort:
    """``frame`` through a ``FrameGuard`` when frames may freeze; else ``frame`` itself."""
    if s.faults.camera_freeze.rate <= 0:
        return frame
    guard = b.AddNamedSystem("frame_guard", FrameGuard(s.servo_period))
    b.Connect(frame, guard.get_input_port())
    return guard.get_output_port()


def add_reading_faults(b: DiagramBuilder, s: Scenario, sensor: SensorPorts, command: OutputPort,
                       num_joints: int) -> SensorPorts:
    """``sensor`` with its reading through ``ReadingFaults`` (and, with stale
    repeats, a ``ReadingGuard`` fed the servo's ``command``) when either fault is on."""
    if not _readings_faulted(s):
        return sensor
    f = s.faults
    faults = b.AddNamedSystem("reading_faults", ReadingFaults(num_joints, s.servo_period, s.seed,
                                                              f.reading_drop.rate, f.reading_stale.rate))
    b.Connect(sensor.reading, faults.get_input_port())
    reading, guard = faults.get_output_port(), None
    if f.reading_stale.rate > 0:
        guard = b.AddNamedSystem("reading_guard", ReadingGuard(num_joints, s.servo_period, s.plant.tau,
                                                               s.delays.t_proprio, f.reading_stale.resolution))
        b.Connect(reading, guard.GetInputPort("reading"))
        b.Connect(command, guard.GetInputPort("command"))
        reading = guard.GetOutputPort("reading")

    def set_initial_q(root_context, q) -> None:
        sensor.set_initial_q(root_context, q)
        first = sensor.reading.Eval(sensor.reading.get_system().GetMyContextFromRoot(root_context))
        faults.set_initial_reading(faults.GetMyMutableContextFromRoot(root_context), first)
        if guard is not None:
            guard.set_initial_reading(guard.GetMyMutableContextFromRoot(root_context), first, q)

    return dataclasses.replace(sensor, reading=reading, set_initial_q=set_initial_q,
                               leaves=sensor.leaves + tuple(x for x in (faults, guard) if x is not None))


def held_frame_age(s: Scenario) -> dict:
    """``{"held_frame_age": s}`` for the policy's reading history when frames
    may be dropped or frozen (the newest frame that arrived may then be older
    than the delays say; its reading must still be in the history), else ``{}``."""
    return {"held_frame_age": HELD_FRAME_AGE} if _frames_faulted(s) else {}


def held_reading_ticks(s: Scenario) -> int:
    """Extra ticks of command history the MPC keeps for held readings: as
    many as the ``ReadingGuard`` keeps (a held reading older than that is
    replayed as if the oldest command had been held before it)."""
    return READING_HOLD_TICKS if _readings_faulted(s) else 0


def effort_windows(s: Scenario) -> list[tuple]:
    """The ``effort_saturation`` windows over the episode (none when off)."""
    f = s.faults.effort_saturation
    return fault_windows(s.seed, "effort_saturation", f.rate, tuple(f.duration), s.duration)
