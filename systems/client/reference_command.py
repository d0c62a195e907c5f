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
    builder, name: build the stage's leaf straight into this
        ``DiagramBuilder`` as ``"<name>/pick_r0"`` (see
        ``rtvla.systems.stage_wiring``); default: a standalone diagram.
"""

from __future__ import annotations

from rtvla.models.arguments import whole_number
from rtvla.systems.stage_wiring import stage_builder
from rtvla.systems.primitive_diagram import PrimitiveDiagram
from pydrake.systems.primitives import Selector, SelectorParams


class ReferenceCommand(PrimitiveDiagram):
    # One C++ Selector, so the baseline costs no Python callback per tick and
    # a single leaf (the simulator visits every leaf on every step: ~0.6 us
    # each at a 1 ms plant step). It has both ports, copies r_0 exactly and
    # reports direct feedthrough from ``reference`` only (its output reads no
    # element of ``joint_reading``), which is why it replaced a MatrixGain
    # plus a PassThrough that only gave the joint reading a port to land on.
    def __init__(self, num_joints: int, horizon: int, builder=None, name: str = "command"):
        self.num_joints = n = whole_number(num_joints, "ReferenceCommand: num_joints", 1)
        self.horizon = whole_number(horizon, "ReferenceCommand: horizon N", 0)
        P = SelectorParams
        params = P(
            inputs=[P.InputPortParams(name="reference", size=(self.horizon + 1) * n),
                    P.InputPortParams(name="joint_reading", size=1 + n)],
            outputs=[P.OutputPortParams(name="command", selections=[
                P.OutputSelection(input_port_index=0, input_offset=i) for i in range(n)])])
        b = stage_builder(builder, name)
        pick = b.AddNamedSystem("pick_r0", Selector(params))
        b.ExportInput(pick.GetInputPort("reference"), "reference")
        b.ExportInput(pick.GetInputPort("joint_reading"), "joint_reading")
        b.ExportOutput(pick.GetOutputPort("command"), "command")
        self._finish(b, "reference_command")
