"""The result of a retiming (``Retiming``) and the finite-difference
derivatives of a retimed chunk (``path_derivatives``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from rtvla.models.retiming.errors import RetimingError
from rtvla.models.retiming.resample import linear_resample


def frozen(x) -> np.ndarray:
    """A read-only float copy of ``x``."""
    a = np.array(x, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Retiming:
    """Result of a retiming method.

    Attributes:
        step_durations: (H-1,) seconds between consecutive waypoints (read-only).
        method: the method's name.
        waypoints: (H, n) the chunk's waypoints, exactly as given (read-only),
            or None.
        status: ``"solved"``; ``"max_iterations"`` or ``"qp_failed"``
            (``accel_sqp`` stopped early: the durations are feasible, not
            optimal; ``note`` says why);
            ``"solved_inaccurate"`` (OSQP's own status, ``paper_qp``).
        iterations: QP iterations (OSQP's ADMM iterations for ``paper_qp``;
            Gauss-Newton steps for ``accel_sqp``; 0 otherwise).
        solve_time: wall seconds of the whole call (validation included).
        objective: the method's cost at the answer (nan where none).
        note: anything the caller should know (e.g. the duration kept was
            not the reference's).
    """

    step_durations: np.ndarray
    method: str
    waypoints: np.ndarray | None = None
    status: str = "solved"
    iterations: int = 0
    solve_time: float = 0.0
    objective: float = float("nan")
    note: str = ""

    def __post_init__(self):
        object.__setattr__(self, "step_durations", frozen(self.step_durations))
        if self.waypoints is not None:
            w = self.waypoints
            if not (isinstance(w, np.ndarray) and not w.flags.writeable):
                w = frozen(w)
            object.__setattr__(self, "waypoints", w)

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return float(np.sum(self.step_durations))

    def times(self, t0: float = 0.0) -> np.ndarray:
        """(H,) waypoint times, starting at ``t0``."""
        return t0 + np.concatenate([[0.0], np.cumsum(self.step_durations)])

    def trajectory(self, t0: float = 0.0):
        """The retimed path as a Drake ``PiecewisePolynomial`` (first-order
        hold through the waypoints, as the executor interpolates)."""
        if self.waypoints is None:
            raise RetimingError("Retiming.trajectory needs the waypoints, and this result has none")
        return PiecewisePolynomial.FirstOrderHold(self.times(t0), self.waypoints.T)

    def resample(self, period: float, t0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The retimed path on a grid ``t0 + k * period`` from the first waypoint
        to (the first grid point at or after) the last: ``(grid (K,), q (K, n))``.
        Linear between waypoints and held at the last one, exactly as
        ``ChunkExecutor`` resamples a ``TimedChunk``."""
        if self.waypoints is None:
            raise RetimingError("Retiming.resample needs the waypoints, and this result has none")
        if not (math.isfinite(period) and period > 0):
            raise RetimingError(f"Retiming.resample: period must be a finite number > 0 s, got {period!r}")
        times = self.times(t0)
        k = max(1, int(math.ceil((times[-1] - t0) / period - 1e-9)) + 1)
        grid = t0 + period * np.arange(k)
        return grid, linear_resample(times, self.waypoints, grid)


def path_derivatives(waypoints, step_durations) -> dict[str, np.ndarray]:
    """Finite-difference velocity, acceleration and jerk of a retimed chunk
    on its own (non-uniform) time grid, in rad/s, rad/s^2, rad/s^3:

    - ``v`` (m, n): ``d_i / dt_i``, the velocity of step ``i``;
    - ``a`` (m-1, n): ``2 (v_k - v_{k-1}) / (dt_{k-1} + dt_k)`` at waypoints
      ``k = 1 .. m-1`` (the three-point formula; ``accel_sqp``'s quantity);
    - ``j`` (m-2, n): ``(a_{k+1} - a_k) / dt_k`` between consecutive
      interior waypoints;
    - ``t_v``, ``t_a``, ``t_j``: the times they refer to (step midpoints,
      waypoints, step midpoints), from the first waypoint at 0;
    - ``w_a``, ``w_j``: each sample's share of time (for time-weighted RMS).
    """
    w = np.asarray(waypoints, dtype=float)
    dt = np.asarray(step_durations, dtype=float)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    v = np.diff(w, axis=0) / dt[:, None]
    S = dt[:-1] + dt[1:]
    a = 2.0 * np.diff(v, axis=0) / S[:, None]
    j = np.diff(a, axis=0) / dt[1:-1, None]
    return {"v": v, "a": a, "j": j, "t_v": 0.5 * (t[:-1] + t[1:]), "t_a": t[1:-1],
            "t_j": 0.5 * (t[1:-2] + t[2:-1]), "w_a": 0.5 * S, "w_j": dt[1:-1]}

