r"""``toppra`` (``ToppraTimeOptimal``) -- the reference for how short the chunk
can be: Drake's ``Toppra`` (time-optimal path parameterisation) on the
C2 cubic spline through the waypoints over the waypoint index, under
``v_max`` and ``a_max`` and (``respect_dt_min``, default) ``dt >= dt_min``
(a virtual joint equal to the path parameter, limited to ``1/dt_min``).
It ignores ``dt_max``, the reference speeds and the lambdas, and its
limits hold on the spline, not exactly on the waypoints' finite
differences. It starts and ends at the reference speed where the limits
allow it (else as fast as they allow, down to rest).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.multibody.optimization import Toppra
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.trajectories import PiecewisePolynomial

from rtvla.models.retiming.base import RetimingMethod
from rtvla.models.retiming.errors import InfeasibleRetimingError, RetimingError
from rtvla.models.retiming.limits import RetimingLimits


def _max_path_speed(dq, ddq, vel, acc) -> float:
    """Largest path speed ``sdot`` at a path point with derivatives ``dq``,
    ``ddq`` at which some path acceleration ``sddot`` keeps every joint
    within ``|dq sdot| <= vel`` and ``|dq sddot + ddq sdot^2| <= acc``."""
    moving = np.abs(dq) > 1e-12
    b_hi = 1e16
    if np.any(moving):
        b_hi = min(b_hi, float(np.min(vel[moving] / np.abs(dq[moving]))) ** 2)
    still = ~moving & (np.abs(ddq) > 0)
    if np.any(still):
        b_hi = min(b_hi, float(np.min(acc[still] / np.abs(ddq[still]))))

    def feasible(b):
        if not np.any(moving):
            return True
        e1 = (acc[moving] - ddq[moving] * b) / dq[moving]
        e2 = (-acc[moving] - ddq[moving] * b) / dq[moving]
        return np.max(np.minimum(e1, e2)) <= np.min(np.maximum(e1, e2))

    if feasible(b_hi):
        return math.sqrt(b_hi)
    lo, hi = 0.0, b_hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return math.sqrt(lo)


class ToppraTimeOptimal(RetimingMethod):
    """Drake's Toppra on the cubic spline through the waypoints: the shortest
    durations under ``v_max``, ``a_max`` (and ``dt_min``); see the module
    docstring. A reference, not a real-time method (its solve time:
    ``analysis/bench_retimer.py``).

    Args:
        limits: ``RetimingLimits`` (``a_max`` required).
        grid_per_step: Toppra grid points per waypoint step (>= 1).
        respect_dt_min: add the virtual joint that keeps ``dt >= dt_min``.
    """

    name = "toppra"

    def __init__(self, limits: RetimingLimits | None = None, grid_per_step: int = 4, respect_dt_min: bool = True):
        super().__init__(limits)
        if int(grid_per_step) != grid_per_step or grid_per_step < 1:
            raise RetimingError(f"ToppraTimeOptimal: grid_per_step must be an integer >= 1, got {grid_per_step!r}")
        self.grid_per_step = int(grid_per_step)
        self.respect_dt_min = bool(respect_dt_min)
        self._plants = {}  # number of path coordinates -> a MultibodyPlant of that many prismatic joints

    def _plant(self, k: int):
        plant = self._plants.get(k)
        if plant is None:
            # Toppra needs a plant with one position per path coordinate; joint
            # limits are all we ask of it, so any chain of k joints will do.
            plant = MultibodyPlant(0.0)
            parent = plant.world_frame()
            for i in range(k):
                body = plant.AddRigidBody(f"b{i}", SpatialInertia(1.0, np.zeros(3), UnitInertia(1.0, 1.0, 1.0)))
                plant.AddJoint(PrismaticJoint(f"j{i}", parent, body.body_frame(), [1.0, 0.0, 0.0]))
                parent = body.body_frame()
            plant.Finalize()
            self._plants[k] = plant
        return plant

    def _solve(self, w, dt_ref):
        L = self.limits
        H, n = w.shape
        v_max, a_max = L.v_max_for(n), L.a_max_for(n)
        s = np.arange(H, dtype=float)
        coords = w
        vel, acc = v_max, a_max
        if self.respect_dt_min:
            coords = np.column_stack([w, s])
            vel = np.append(v_max, 1.0 / L.dt_min)
            acc = np.append(a_max, 1e9)
        if H == 2:
            path = PiecewisePolynomial.FirstOrderHold(s, coords.T)
        else:
            path = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, coords.T, False)
        vel = np.where(np.isfinite(vel), vel, 1e9)
        grid = np.linspace(0.0, H - 1.0, self.grid_per_step * (H - 1) + 1)
        # Start and end at the reference speed, clipped to what the limits allow there.
        ends = [min(1.0 / dtr, _max_path_speed(path.EvalDerivative(si, 1).ravel(),
                                               path.EvalDerivative(si, 2).ravel(), vel, acc))
                for si, dtr in ((0.0, dt_ref[0]), (H - 1.0, dt_ref[-1]))]
        note = ""
        # A refused boundary speed is expected here (we retry lower): keep
        # Drake's "not controllable" messages out of the log while we try.
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.CRITICAL)
        try:
            traj = self._attempts(path, coords, grid, vel, acc, ends)
        finally:
            drake_log.setLevel(level)
        if traj is None:
            raise InfeasibleRetimingError("toppra found no feasible time parameterisation, not even from rest")
        traj, scale = traj
        if scale != 1.0:
            note = (f"boundary path speeds lowered to {scale:g} x the reference "
                    "(the limits do not allow the reference speed there)")
        t_grid = np.asarray(traj.get_segment_times(), dtype=float)
        if t_grid.size != grid.size:
            raise RetimingError(f"toppra returned {t_grid.size} break times for {grid.size} grid points")
        dt = np.diff(t_grid[:: self.grid_per_step])
        if self.respect_dt_min:
            dt = np.maximum(dt, L.dt_min)  # round-off only: the virtual joint keeps dt >= dt_min
        return {"step_durations": dt, "note": note}

    def _attempts(self, path, coords, grid, vel, acc, ends):
        for attempt in range(12):
            scale = 0.5**attempt if attempt < 11 else 0.0
            toppra = Toppra(path, self._plant(coords.shape[1]), grid)
            toppra.AddJointVelocityLimit(-vel, vel)
            toppra.AddJointAccelerationLimit(-acc, acc)
            traj = toppra.SolvePathParameterization(ends[0] * scale, ends[1] * scale)
            if traj is not None:
                return traj, scale
        return None

