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
    name: the leaf is ``"<name>/pick_r0"``.

``add_reference_command`` adds the leaf to the caller's ``DiagramBuilder``
and returns ``CommandPorts``.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import Selector, SelectorParams

from rtvla.models.arguments import whole_number


@dataclass(frozen=True)
class CommandPorts:
    """Ports of a command stage: inputs ``reference`` and ``joint_reading``,
    output ``command`` (see the module docstring)."""

    reference: InputPort
    joint_reading: InputPort
    command: OutputPort


def add_reference_command(builder: DiagramBuilder, num_joints: int, horizon: int,
                          name: str = "command") -> CommandPorts:
    """Add the baseline command stage (one leaf) to ``builder``."""
    # One C++ Selector, so the baseline costs no Python callback per tick and
    # a single leaf (the simulator visits every leaf on every step). It has
    # both ports, copies r_0 exactly and reports direct feedthrough from
    # ``reference`` only (its output reads no element of ``joint_reading``),
    # which is why it replaced a MatrixGain plus a PassThrough that only gave
    # the joint reading a port to land on.
    n = whole_number(num_joints, "ReferenceCommand: num_joints", 1)
    horizon = whole_number(horizon, "ReferenceCommand: horizon N", 0)
    P = SelectorParams
    params = P(
        inputs=[P.InputPortParams(name="reference", size=(horizon + 1) * n),
                P.InputPortParams(name="joint_reading", size=1 + n)],
        outputs=[P.OutputPortParams(name="command", selections=[
            P.OutputSelection(input_port_index=0, input_offset=i) for i in range(n)])])
    pick = builder.AddNamedSystem(f"{name}/pick_r0", Selector(params))
    return CommandPorts(reference=pick.GetInputPort("reference"), joint_reading=pick.GetInputPort("joint_reading"),
                        command=pick.GetOutputPort("command"))
