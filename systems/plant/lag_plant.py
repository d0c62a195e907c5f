"""LagPlant: the ideal first-order servo lag, for fast studies.

The paper's model of a position-servoed arm (section 4.2)::

    q[k+1] = a q[k] + (1 - a) y[k],   a = exp(-h / tau)

run as a Drake ``LinearSystem`` (C++; no Python callback per tick), so a
LagPlant episode costs almost nothing beyond the controller.

Ports (same names and sizes as ``ArmPlant``):

- input  ``command`` (n, rad): position target ``y``, sampled every ``h``.
- output ``q`` (n, rad): joint position; after the update at ``t_k`` it holds
  ``q[k+1]``, the value in effect on ``(t_k, t_{k+1}]``.
- output ``v`` (n, rad/s): ``(q[k+1] - q[k]) / h``, the mean velocity over the
  step just taken (a backward difference, so no direct feedthrough).

The state is ``[q, q_prev]`` (2n); no output depends directly on ``command``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.primitives import LinearSystem

from rtvla.models.arguments import whole_number
from rtvla.models.servo.lag import pole
from rtvla.systems.stage_wiring import split, stage_builder
from rtvla.systems.primitive_diagram import PrimitiveDiagram


class LagPlant(PrimitiveDiagram):
    """First-order lag ``q[k+1] = a q[k] + (1-a) y[k]`` with ``a = exp(-h/tau)``.

    Args:
        num_joints: number of joints n (>= 1).
        tau: lag time constant in seconds (> 0).
        period: servo period h in seconds (> 0); the plant's discrete step.
        initial_q: initial joint positions (n,), rad; the arm starts at rest.
        builder, name: build the stage's leaves straight into this
            ``DiagramBuilder`` as ``"<name>/<element>"`` (see
            ``rtvla.systems.stage_wiring``); default: a standalone diagram.
    """

    def __init__(self, num_joints: int, tau: float, period: float, initial_q=None, builder=None, name: str = "plant"):
        num_joints = whole_number(num_joints, "LagPlant: num_joints", 1)
        if not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"LagPlant: tau must be a finite number > 0 s, got {tau!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"LagPlant: period must be a finite number > 0 s, got {period!r}")
        n = int(num_joints)
        q0 = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"LagPlant: initial_q must be {n} finite values, got {initial_q!r}")
        self.num_joints = n
        self.tau = float(tau)
        self.period = float(period)
        self.a = pole(period, tau)
        self.initial_q = q0.copy()

        a = self.a
        eye = np.eye(n)
        zero = np.zeros((n, n))
        A = np.block([[a * eye, zero], [eye, zero]])
        B = np.vstack([(1.0 - a) * eye, zero])
        C = np.block([[eye, zero], [eye / period, -eye / period]])
        D = np.zeros((2 * n, n))
        b = stage_builder(builder, name)
        lin = b.AddNamedSystem("lag", LinearSystem(A, B, C, D, period))
        lin.configure_default_state(np.concatenate([q0, q0]))
        self._lin = lin
        b.ExportInput(lin.get_input_port(), "command")
        # LinearSystem has one output [q; v]; split it (a Selector, which
        # unlike a Demultiplexer does not depend on time; see stage_wiring).
        qv = b.AddNamedSystem("split", split([n, n], ["q", "v"]))
        b.Connect(lin.get_output_port(), qv.get_input_port())
        b.ExportOutput(qv.GetOutputPort("q"), "q")
        b.ExportOutput(qv.GetOutputPort("v"), "v")
        self._finish(b, "lag_plant")

    def set_initial_q(self, context, q) -> None:
        """Put the arm at rest at ``q``; ``context`` is this plant's own context
        (``plant.GetMyMutableContextFromRoot(root_context)``)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(f"LagPlant.set_initial_q: q must be {self.num_joints} finite values, got {q!r}")
        self.diagram.GetMutableSubsystemContext(self._lin, context).SetDiscreteState(np.concatenate([q, q]))
