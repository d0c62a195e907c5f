"""ReferenceCommand: the baseline command stage -- command = reference.

Client side, between the executor and the servo. The baseline sends the
reference for the tick as the position command, with no compensation for the
servo's lag (the paper's "command = reference"); the lag-compensating MPC
(``LagMpc``) replaces it behind the same ports.

Ports:

- input  ``reference`` ((N+1) n, rad): the executor's horizon ``r_0 .. r_N``.
- input  ``joint_reading`` (1 + n): ``[stamp, q...]``. Unused by the
  baseline (declared so both command stages are wired the same way); the MPC
  estimates the current state from it.
- output ``command`` (n, rad): ``r_0``. Direct feedthrough from
  ``reference`` only.

Args:
    num_joints: n.
    horizon: N.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from rtvla.systems.primitive_diagram import PrimitiveDiagram
from pydrake.systems.primitives import MatrixGain, PassThrough


class ReferenceCommand(PrimitiveDiagram):
    # Built from C++ primitives (a MatrixGain that picks r_0) so the baseline
    # costs no Python callback per tick; the joint reading goes into a
    # PassThrough only so that the port exists with the MPC's name and size.
    def __init__(self, num_joints: int, horizon: int):
        self.num_joints = n = int(num_joints)
        self.horizon = int(horizon)
        b = DiagramBuilder()
        pick = np.zeros((n, (self.horizon + 1) * n))
        pick[:, :n] = np.eye(n)
        gain = b.AddNamedSystem("pick_r0", MatrixGain(pick))
        sink = b.AddNamedSystem("unused_joint_reading", PassThrough(1 + n))
        b.ExportInput(gain.get_input_port(), "reference")
        b.ExportInput(sink.get_input_port(), "joint_reading")
        b.ExportOutput(gain.get_output_port(), "command")
        self._finish(b, "reference_command")
