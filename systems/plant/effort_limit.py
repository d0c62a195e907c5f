"""EffortLimit: the arm servo's torque, clipped lower in fault windows.

Added to the ArmPlant only when ``faults.effort_saturation`` is on. Inside a
window only ``scale`` of each joint's effort limit is available (a weak
supply, a hot motor); outside it the full limit (which MultibodyPlant
enforces anyway). The servo's two torque parts (the held feed-forward
``Kp y_h + g_h`` and the feedback ``-Kp q - Kd v``) are summed here, clipped,
and sent to the plant's actuation input -- so a Python evaluation per plant
step, which the nominal arm (summing in MultibodyPlant) does not pay.

Ports:

- input  ``feedforward`` (n, N m), input ``feedback`` (n, N m).
- output ``torque`` (n, N m): ``clip(ff + fb, -l, l)``, ``l = scale x
  effort limit`` in a window, the effort limit otherwise.

``fault_events``: one ``FaultEvent`` per window begun by the context's time.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from rtvla.models.faults import FaultEvent, in_window


def window_events(windows, t: float, name: str = "effort_saturation", detail: str = "") -> list[FaultEvent]:
    """The windows begun by ``t`` as ``FaultEvent`` s."""
    return [FaultEvent(name, a, b, detail) for a, b in windows if a <= t]


class EffortLimit(LeafSystem):
    def __init__(self, effort_limit, windows, scale: float):
        super().__init__()
        self.limit = np.asarray(effort_limit, dtype=float)
        n = self.limit.size
        self.windows, self.scale = tuple((float(a), float(b)) for a, b in windows), float(scale)
        self._ff = self.DeclareVectorInputPort("feedforward", n)
        self._fb = self.DeclareVectorInputPort("feedback", n)
        self.DeclareVectorOutputPort("torque", n, self._calc)

    def _calc(self, context, output) -> None:
        u = self._ff.Eval(context) + self._fb.Eval(context)
        lim = self.limit * self.scale if in_window(self.windows, context.get_time()) else self.limit
        output.SetFromVector(np.clip(u, -lim, lim))

    def fault_events(self, context) -> list[FaultEvent]:
        return window_events(self.windows, context.get_time(), detail=f"torque limited to {self.scale:g} x limit")
