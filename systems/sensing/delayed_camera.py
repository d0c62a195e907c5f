"""DelayedCamera: frames that are late, and stamped later than they were taken.

A real camera exposes at ``t_exp``, stamps the frame ``t_exp + t_camera`` and
delivers it ``t_readout`` after the stamp (paper, section 3.1; docs/design.md, Reference figures:
55 ms and 33 ms for a RealSense D435 at 30 fps). The content of a frame is a
snapshot of the world vector at ``t_exp`` (the value a sampler sees at that
instant, before any discrete update at ``t_exp``; see ``ProprioSensor``).

Exposures happen at ``t_exp = phase + k / fps``, k = 0, 1, ...

Ports:

- input  ``world`` (m): the world state to photograph (e.g. true joint
  positions and object poses).
- output ``frame`` (abstract ``Frame`` or ``None``): the newest frame with
  ``t_available <= t``; ``None`` before the first frame arrives. Computed
  from the stored frames and the current time, so a frame is never seen early
  and is seen from the first instant it is available (with zero total delay:
  from just after its exposure, since a sampler at an instant sees the world
  before that instant's updates).
- output ``last_capture`` (4 + m): ``[index, t_exposure, stamp, t_available,
  content...]`` of the newest exposure (available or not), for logging; index
  -1 before the first exposure. A state output port.
- output ``faults`` (3), only with a fault rate > 0: ``[code of the newest
  exposure (0 delivered, 1 dropped, 2 frozen), frames dropped, frames frozen]``.

Faults (``faults=CameraFaults(...)``; rates 0 leave the camera as without):
``camera_drop`` -- a frame is never stored, so ``frame`` stays on the newest
frame that did arrive; ``camera_freeze`` -- the frame carries the previous
exposure's content with its own new stamp. Each is a seeded draw per frame
index (``rtvla.models.faults``), so ``fault_events`` rebuilds the events from
the exposure count in the state.

Args:
    world_size: m.
    fps: frames per second (> 0).
    t_camera: exposure-to-stamp delay (s, >= 0).
    t_readout: stamp-to-arrival delay (s, >= 0).
    phase: time of the first exposure (s, in [0, 1/fps)).
    faults: the frame faults (``CameraFaults``), or None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.models.arguments import whole_number
from rtvla.models.faults import FaultEvent, fault_hits
from rtvla.systems.messages import Frame

_EPS = 1e-9
DELIVERED, DROPPED, FROZEN = 0, 1, 2


@dataclass(frozen=True)
class CameraFaults:
    """The camera's faults: the episode's seed and each fault's probability per frame."""

    seed: int = 0
    drop_rate: float = 0.0
    freeze_rate: float = 0.0

    def code(self, index: int) -> int:
        """What happens to frame ``index``: a drop wins over a freeze; the
        first frame cannot freeze (there is no previous content to repeat)."""
        if fault_hits(self.seed, "camera_drop", index, self.drop_rate):
            return DROPPED
        if index > 0 and fault_hits(self.seed, "camera_freeze", index, self.freeze_rate):
            return FROZEN
        return DELIVERED


class DelayedCamera(LeafSystem):
    def __init__(self, world_size: int, fps: float, t_camera: float, t_readout: float, phase: float = 0.0,
                 faults: CameraFaults | None = None):
        super().__init__()
        for name, value in (("t_camera", t_camera), ("t_readout", t_readout)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"DelayedCamera: {name} must be a finite delay >= 0 s, got {value!r}")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"DelayedCamera: fps must be > 0, got {fps!r}")
        if not (math.isfinite(phase) and 0 <= phase < 1.0 / fps):
            raise ValueError(f"DelayedCamera: phase must be in [0, 1/fps) = [0, {1.0 / fps}) s, got {phase!r}")
        self.world_size = m = whole_number(world_size, "DelayedCamera: world_size", 1)
        self.fps = float(fps)
        self.t_camera = float(t_camera)
        self.t_readout = float(t_readout)
        self.phase = float(phase)
        self._row = 4 + m
        # Frames in flight at once: those exposed in the last (t_camera + t_readout).
        self._slots = int(math.ceil((t_camera + t_readout) * fps)) + 2

        self._world = self.DeclareVectorInputPort("world", m)
        # [count | ring of slots x (4 + m)] in one group and the newest capture
        # in its own (it is the ``last_capture`` state port): an exposure then
        # costs four pybind calls (~2 us each here), not nine.
        # Faults on: one more row, the newest frame that arrived (a dropped
        # frame leaves a gap, and the frames in flight behind it may reuse
        # the slot of the last one that arrived).
        on = faults is not None and (faults.drop_rate > 0 or faults.freeze_rate > 0)
        self.faults = faults if on else None
        self._rows = self._slots + (1 if on else 0)
        self._ring = self.DeclareDiscreteState(np.concatenate([[0.0], np.full(self._rows * self._row, -1.0)]))
        self._last = self.DeclareDiscreteState(np.concatenate([[-1.0, np.nan, np.nan, np.nan], np.zeros(m)]))
        self.DeclareAbstractOutputPort(
            "frame", lambda: AbstractValue.Make(None), self._calc_frame,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket()})
        self.DeclareStateOutputPort("last_capture", self._last)
        # Faults on: their own state group and port, so that without them the
        # camera (and the log) is exactly as it was.
        if on:
            self._fault_state = self.DeclareDiscreteState(np.zeros(3))
            self.DeclareStateOutputPort("faults", self._fault_state)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / fps, phase, self._expose)

    def exposure_time(self, index: int) -> float:
        return self.phase + index / self.fps

    def _expose(self, context, discrete_state):
        x = discrete_state.get_mutable_value(self._ring)
        k = int(x[0])
        t_exp = self.exposure_time(k)
        if abs(t_exp - context.get_time()) > 1e-6:
            raise RuntimeError(f"DelayedCamera: exposure {k} fired at {context.get_time()} s, expected {t_exp} s")
        stamp = t_exp + self.t_camera
        last = discrete_state.get_mutable_value(self._last)
        last[0] = k
        last[1] = t_exp
        last[2] = stamp
        last[3] = stamp + self.t_readout
        code = self.faults.code(k) if self.faults is not None else DELIVERED
        if code != FROZEN:  # frozen: the previous exposure's content (still in last[4:]) under the new stamp
            last[4:] = self._world.Eval(context)
        x[0] = k + 1.0
        if self.faults is not None:
            f = discrete_state.get_mutable_value(self._fault_state)
            f[0] = code
            if code != DELIVERED:
                f[code] += 1.0
            self._keep_arrived(x, context.get_time())
            if code == DROPPED:
                return  # never stored: the frame never arrives
        a = 1 + (k % self._slots) * self._row
        x[a:a + self._row] = last

    def _keep_arrived(self, x, t):
        """Copy the newest frame that has arrived by ``t`` into the last row, before its slot is reused."""
        ring = x[1:].reshape(self._rows, self._row)
        ok = (ring[:, 0] >= 0) & (ring[:, 3] <= t + _EPS)
        if ok.any():
            i = int(np.where(ok, ring[:, 0], -1.0).argmax())
            if ring[i, 0] > ring[-1, 0]:
                ring[-1] = ring[i]

    def fault_events(self, context) -> list[FaultEvent]:
        """A ``FaultEvent`` per dropped or frozen frame so far, at the time it would have arrived."""
        if self.faults is None:
            return []
        names = {DROPPED: "camera_drop", FROZEN: "camera_freeze"}
        events = []
        for k in range(int(context.get_discrete_state(self._ring).value()[0])):
            code = self.faults.code(k)
            if code != DELIVERED:
                t = self.exposure_time(k) + self.t_camera + self.t_readout
                events.append(FaultEvent(names[code], t, t, f"frame {k} {names[code].removeprefix('camera_')}"))
        return events

    def _calc_frame(self, context, output):
        ring = context.get_discrete_state(self._ring).value()[1:].reshape(self._rows, self._row)
        t = context.get_time()
        index = ring[:, 0]
        ok = (index >= 0) & (ring[:, 3] <= t + _EPS)
        if not ok.any():
            output.set_value(None)
            return
        # The newest frame available: the largest index among the rows that
        # are; rows that are not count as -1 (every real index is >= 0).
        r = ring[np.where(ok, index, -1.0).argmax()]
        output.set_value(Frame(index=int(r[0]), t_exposure=float(r[1]), stamp=float(r[2]),
                               t_available=float(r[3]), content=r[4:]))
