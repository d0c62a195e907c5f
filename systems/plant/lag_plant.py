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
``add_lag_plant`` adds it to the caller's ``DiagramBuilder`` (its leaves
``"<name>/lag"`` and ``"<name>/split"``) and returns its ``PlantPorts``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem

from rtvla.models.arguments import whole_number
from rtvla.models.servo.lag import pole
from rtvla.systems.plant.ports import PlantPorts
from rtvla.systems.plumbing import split


def add_lag_plant(builder: DiagramBuilder, num_joints: int, tau: float, period: float, initial_q=None,
                  name: str = "plant") -> PlantPorts:
    """Add the first-order lag ``q[k+1] = a q[k] + (1-a) y[k]``, ``a = exp(-h/tau)``, to ``builder``.

    Args:
        num_joints: number of joints n (>= 1).
        tau: lag time constant in seconds (> 0).
        period: servo period h in seconds (> 0); the plant's discrete step.
        initial_q: initial joint positions (n,), rad; the arm starts at rest.
        name: prefix of the leaves' names.
    """
    num_joints = whole_number(num_joints, "LagPlant: num_joints", 1)
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"LagPlant: tau must be a finite number > 0 s, got {tau!r}")
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"LagPlant: period must be a finite number > 0 s, got {period!r}")
    n = int(num_joints)
    q0 = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"LagPlant: initial_q must be {n} finite values, got {initial_q!r}")

    a = pole(period, tau)
    eye = np.eye(n)
    zero = np.zeros((n, n))
    A = np.block([[a * eye, zero], [eye, zero]])
    B = np.vstack([(1.0 - a) * eye, zero])
    C = np.block([[eye, zero], [eye / period, -eye / period]])
    D = np.zeros((2 * n, n))
    lin = builder.AddNamedSystem(f"{name}/lag", LinearSystem(A, B, C, D, period))
    lin.configure_default_state(np.concatenate([q0, q0]))
    # LinearSystem has one output [q; v]; split it (a Selector, which
    # unlike a Demultiplexer does not depend on time; see plumbing).
    qv = builder.AddNamedSystem(f"{name}/split", split([n, n], ["q", "v"]))
    builder.Connect(lin.get_output_port(), qv.get_input_port())

    def set_initial_q(root_context, q) -> None:
        """Put the arm at rest at ``q`` in ``root_context``."""
        q = np.asarray(q, dtype=float)
        if q.shape != (n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"LagPlant.set_initial_q: q must be {n} finite values, got {q!r}")
        lin.GetMyMutableContextFromRoot(root_context).SetDiscreteState(np.concatenate([q, q]))

    return PlantPorts(command=lin.get_input_port(), q=qv.GetOutputPort("q"), v=qv.GetOutputPort("v"),
                      q_read=qv.GetOutputPort("q"), num_joints=n, set_initial_q=set_initial_q)
