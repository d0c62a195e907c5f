"""Demonstration paths: a joint path ``q(s)`` over demonstration time ``s``.

A demonstration defines "1x": the speed at which a teleoperator moved. The
scripted policy follows such a path; speed-ups are measured against it.

Two shapes, both Drake ``PiecewisePolynomial`` s through random via points:

- ``ramps``: straight moves at constant joint velocity between dwells
  (first-order hold). Its corners are where a servo lag shows as a constant
  time shift on the ramp and an exponential settle at starts and stops.
- ``smooth``: the same via points joined by shape-preserving cubics with zero
  velocity at the dwells, closer to a human demonstration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

KINDS = ("ramps", "smooth")


@dataclass(frozen=True)
class DemoPath:
    """``q(s)`` for ``s`` in ``[0, duration]``, held constant outside.

    Attributes:
        kind: ``ramps`` or ``smooth``.
        knot_times: (K,) demonstration times of the via points (s).
        knots: (K, n) via points (rad).
    """

    kind: str
    knot_times: np.ndarray
    knots: np.ndarray

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"DemoPath.kind must be one of {KINDS}, got {self.kind!r}")
        t = np.asarray(self.knot_times, dtype=float)
        q = np.asarray(self.knots, dtype=float)
        if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size or t.size < 2:
            raise ValueError(f"DemoPath: need K >= 2 knot times and (K, n) knots, got {t.shape} and {q.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ValueError("DemoPath: knot_times and knots must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("DemoPath: knot_times must be strictly increasing")
        if self.kind == "ramps":
            pp = PiecewisePolynomial.FirstOrderHold(t, q.T)
        else:
            pp = PiecewisePolynomial.CubicShapePreserving(t, q.T, zero_end_point_derivatives=True)
        object.__setattr__(self, "_pp", pp)

    @property
    def duration(self) -> float:
        return float(self.knot_times[-1])

    @property
    def num_joints(self) -> int:
        return int(self.knots.shape[1])

    def __call__(self, s) -> np.ndarray:
        """Positions at demonstration times ``s`` (scalar or (m,)): (m, n)."""
        # np.maximum/np.minimum: np.clip's Python-level wrapper costs more than
        # the clipping at the sizes a chunk asks for (same values).
        s = np.minimum(np.maximum(np.atleast_1d(np.asarray(s, dtype=float)), self.knot_times[0]),
                       self.knot_times[-1])
        return self._pp.vector_values(s).T


def generate_demo_path(seed: int, start_q, duration: float, amplitude: float = 0.4,
                       move_time: float = 1.2, dwell_time: float = 0.4, kind: str = "ramps",
                       lower=None, upper=None) -> DemoPath:
    """A random demonstration: moves of ``move_time`` s between dwells of ``dwell_time`` s.

    Via points are ``start_q + amplitude * U(-1, 1)`` per joint (clipped into
    ``[lower, upper]`` if given), so the demonstration's joint speed is about
    ``amplitude / move_time`` -- 0.33 rad/s by default, a slow teleoperator.
    The path starts at rest at ``start_q`` and covers at least ``duration`` s.
    """
    q0 = np.asarray(start_q, dtype=float)
    for name, v in (("duration", duration), ("amplitude", amplitude), ("move_time", move_time)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"generate_demo_path: {name} must be > 0, got {v!r}")
    if not (math.isfinite(dwell_time) and dwell_time >= 0):
        raise ValueError(f"generate_demo_path: dwell_time must be >= 0, got {dwell_time!r}")
    rng = np.random.default_rng(int(seed))
    times, knots = [0.0], [q0]
    t = 0.0
    if dwell_time > 0:
        t += dwell_time
        times.append(t)
        knots.append(q0)
    while t < duration:
        target = q0 + amplitude * rng.uniform(-1.0, 1.0, size=q0.size)
        if lower is not None:
            target = np.maximum(target, np.asarray(lower, dtype=float))
        if upper is not None:
            target = np.minimum(target, np.asarray(upper, dtype=float))
        t += move_time
        times.append(t)
        knots.append(target)
        if dwell_time > 0:
            t += dwell_time
            times.append(t)
            knots.append(target)
    return DemoPath(kind=kind, knot_times=np.array(times), knots=np.array(knots))
