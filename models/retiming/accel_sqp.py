r"""``accel_sqp`` (``AccelSqp``) -- the same intent as the paper's QP in physical
units (notation of ``rtvla.models.retiming``). Over the durations ``dt`` it
minimises::

    lambda_time * sum_i (dt_ref_i / dt_i - 1)^2                 (relative speed change)
  + lambda_acc  * sum_k sum_j (acc_kj / a_max_j)^2              (acceleration / limit)
  + lambda_jerk * sum_k sum_j (jerk_kj * dt_max / a_max_j)^2    (jerk, same unit per dt_max)

where ``acc_k = 2 (v_k - v_{k-1}) / (dt_{k-1} + dt_k)`` is the true
finite-difference joint acceleration (rad/s^2) of the retimed path at
waypoint ``k`` (the three-point formula on the non-uniform time grid),
``k = 1 .. m-1``, and ``jerk_k = (acc_{k+1} - acc_k) / dt_k`` its
difference over step ``k`` (rad/s^3); ``path_derivatives`` computes both.
With ``boundary="reference"`` (default) the sums also hold the two ends:
the chunk is entered at ``v_start`` (default: the first step's reference
velocity ``d_0 / dt_ref_0``; ``TemporalRetimer`` passes the velocity of the
chunk being spliced into) and left at the last step's reference velocity,
through a virtual step of the same duration, so that a retimed chunk
joins the plan it continues without a velocity step. Subject to
``dt_min <= dt_i <= dt_max``, ``dt_i >= |d_ij| / v_max_j`` (the velocity
limit, linear in ``dt``) and, with ``keep_duration=True`` (default),
``sum_i dt_i = sum_i dt_ref_i``: "spread the acceleration through the
chunk without altering the average speed". The jerk term is ours (not
the paper's, ``lambda_jerk`` = 1 by default): without it the optimiser
squeezes still or slow steps to ``dt_min`` right next to a slowed move,
and the acceleration then switches on within 8 ms.

Every constraint is linear in ``dt``; only the acceleration (a rational
function of two durations) and the jerk (of three) are not, so the
problem is a nonlinear least-squares problem under linear constraints,
non-convex. It is solved by a sequence of convex QPs: constrained
Gauss-Newton with Levenberg-Marquardt damping. Each QP minimises the
residuals linearised at the current durations plus ``mu ||dt - dt^k||^2``
under the exact linear constraints (a pentadiagonal Hessian; OSQP, set
up once per shape, then updated and warm-started); a step is kept only if
the true cost drops, and ``mu`` adapts to how well the linear model
predicted the drop. The QP's answer is projected onto the constraints
(box and total duration, exactly), so every iterate is feasible and
stopping early (``ftol``, ``max_iterations``) still gives a valid chunk;
the answer is a local optimum, started from the reference. Why not a
convex reformulation: the classic one (TOPP in ``b = sdot^2``, Verscheure
et al. 2009) assumes piecewise-constant *path acceleration* between grid
points, which is not the executor's piecewise-constant *velocity*
(linear interpolation), and its ``dt >= dt_min`` bound is not convex in
``b``; a general NLP solver (SLSQP) finds the same optimum, 20x slower.
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.models.retiming.base import RetimingMethod
from rtvla.models.retiming.chunk import check_chunk
from rtvla.models.retiming.errors import RetimingError, SolverFailedError
from rtvla.models.retiming.limits import RetimingLimits, step_bounds
from rtvla.models.retiming.qp_backends import OsqpBackend, QpBackend
from rtvla.models.retiming.result import Retiming
from rtvla.models.retiming.sparsity import SparsityPatterns, identity_row_data


def _project_box_sum(y, lo, hi, w, total):
    """Euclidean projection of ``y`` onto ``{lo <= x <= hi, w'x = total}`` (w > 0):
    ``clip(y - nu w, lo, hi)`` with ``nu`` found by Newton steps on the
    piecewise-linear ``w'x(nu) - total`` (safeguarded by bisection)."""
    def x_of(nu):
        return np.clip(y - nu * w, lo, hi)

    nu, a, b = 0.0, None, None  # f(a) > 0 > f(b)
    for _ in range(100):
        x = x_of(nu)
        f = float(w @ x - total)
        if abs(f) <= 1e-14 * max(1.0, abs(total)):
            return x
        if f > 0:
            a = nu
        else:
            b = nu
        free = (x > lo) & (x < hi)
        slope = float(w[free] @ w[free])
        nxt = nu + f / slope if slope > 0 else None
        if nxt is None or (a is not None and nxt <= a) or (b is not None and nxt >= b):
            if a is None:
                nxt = nu + abs(f) + 1.0
            elif b is None:
                nxt = nu - abs(f) - 1.0
            else:
                nxt = 0.5 * (a + b)
        nu = nxt
    return x_of(nu)


class AccelSqp(RetimingMethod):
    """Least squared true joint acceleration (and jerk), by sequential convex
    QPs; see the module docstring for the problem and why this method.

    Variables are ``x_i = dt_i / dt_ref_i`` (1 = the reference). Each
    iteration solves one QP with a banded (pentadiagonal) Hessian under the
    exact linear constraints (OSQP, set up once per (m, keep_duration), then
    updated and warm-started from the current iterate).

    Args:
        limits: ``RetimingLimits`` (``a_max`` required: the unit of the
            acceleration and jerk terms).
        keep_duration: keep ``sum dt = sum dt_ref`` (the nearest feasible
            total if the bounds exclude it, see ``Retiming.note``).
        boundary: ``"reference"`` -- also penalise the acceleration of
            entering at ``v_start`` (default: the first step's reference
            velocity) and of leaving at the last step's reference velocity
            (and the jerk next to them); ``"free"`` -- interior waypoints only.
        max_iterations: Gauss-Newton steps at most (status
            ``"max_iterations"`` if reached; the answer is still feasible).
        ftol: stop when an accepted step lowers the cost by less than this
            fraction of it.
        xtol: ... or when no duration changes by more than this fraction of
            its reference.
        backend: a ``QpBackend`` (default a new ``OsqpBackend``).
    """

    name = "accel_sqp"

    def __init__(self, limits: RetimingLimits | None = None, keep_duration: bool = True,
                 boundary: str = "reference", max_iterations: int = 50, ftol: float = 1e-4, xtol: float = 1e-4,
                 backend: QpBackend | None = None):
        super().__init__(limits)
        if boundary not in ("reference", "free"):
            raise RetimingError(f"AccelSqp: boundary must be 'reference' or 'free', got {boundary!r}")
        if isinstance(max_iterations, bool) or int(max_iterations) != max_iterations or max_iterations < 1:
            raise RetimingError(f"AccelSqp: max_iterations must be an integer >= 1, got {max_iterations!r}")
        for name, v in (("ftol", ftol), ("xtol", xtol)):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise RetimingError(f"AccelSqp: {name} must be a finite number > 0, got {v!r}")
        self.keep_duration = bool(keep_duration)
        self.boundary = boundary
        self.max_iterations = int(max_iterations)
        self.ftol = float(ftol)
        self.xtol = float(xtol)
        self.backend = backend if backend is not None else OsqpBackend()
        self._patterns = SparsityPatterns()
        self.trace: list | None = None  # set to a list to record every iteration (dicts)

    # ------------------------------------------------- cost and GN model
    def _setup(self, w, dt_ref, v_start=None) -> dict:
        """Everything about a validated chunk that does not change with ``x``."""
        L = self.limits
        n = w.shape[1]
        m = dt_ref.size
        d = np.diff(w, axis=0)
        a_max = L.a_max_for(n)
        if self.boundary == "reference":
            v_in = d[0] / dt_ref[0] if v_start is None else v_start
            v_out = d[-1] / dt_ref[-1]
            jerk_weight = np.ones(m)
        else:
            v_in = v_out = None
            jerk_weight = np.zeros(m)
            jerk_weight[1:m - 1] = 1.0
        return {"d": d, "dt_ref": dt_ref, "v_in": v_in, "v_out": v_out,
                "w_acc": math.sqrt(L.lambda_acc) / a_max,
                "w_jerk": (math.sqrt(L.lambda_jerk) * L.dt_max / a_max)[None, :] * jerk_weight[:, None]}

    def _terms(self, x, c: dict):
        """Cost at ``x`` and its Gauss-Newton model: ``(cost, bands, g)`` with
        ``bands = (diag, sup1, sup2)`` of ``J'J`` and ``g = J'r``.

        Acceleration points ``p = 0..m`` (``p`` at waypoint ``p``; 0 and m
        are the boundary terms, zero with ``boundary="free"``) depend on
        ``x_{p-1}, x_p``; jerk points ``p = 0..m-1`` (between acceleration
        points p and p+1, over step p) on ``x_{p-1}, x_p, x_{p+1}``. Sums
        are accumulated on arrays padded by one dummy variable at each end.
        """
        d, dt_ref, w_acc, w_jerk = c["d"], c["dt_ref"], c["w_acc"], c["w_jerk"]
        m, n = d.shape
        dt = dt_ref * x
        v = d / dt[:, None]                      # (m, n) step velocities
        dv = -v / x[:, None]                     # d v_i / d x_i
        A = np.zeros((m + 1, n))                 # acceleration at points 0..m
        G = np.zeros((m + 1, n))                 # d A_p / d x_{p-1}
        K = np.zeros((m + 1, n))                 # d A_p / d x_p
        if m > 1:
            S = (dt[:-1] + dt[1:])[:, None]
            A[1:m] = 2.0 * (v[1:] - v[:-1]) / S
            G[1:m] = (-2.0 * dv[:-1] - A[1:m] * dt_ref[:-1, None]) / S
            K[1:m] = (2.0 * dv[1:] - A[1:m] * dt_ref[1:, None]) / S
        if c["v_in"] is not None:
            A[0] = (v[0] - c["v_in"]) / dt[0]
            K[0] = (dv[0] - A[0] * dt_ref[0]) / dt[0]
            A[m] = (c["v_out"] - v[-1]) / dt[-1]
            G[m] = (-dv[-1] - A[m] * dt_ref[-1]) / dt[-1]
        # jerk over step p = (A_{p+1} - A_p) / dt_p, p = 0..m-1
        J = (A[1:] - A[:-1]) / dt[:, None]
        Jl = -G[:-1] / dt[:, None]                                        # d/dx_{p-1}
        Jm = (G[1:] - K[:-1]) / dt[:, None] - J * (dt_ref / dt)[:, None]  # d/dx_p
        Jr = K[1:] / dt[:, None]                                          # d/dx_{p+1}
        sl = math.sqrt(self.limits.lambda_time)
        rt = sl * (1.0 / x - 1.0)
        jt = -sl / x**2
        ra, Ga, Ka = A * w_acc, G * w_acc, K * w_acc
        rj, Jl, Jm, Jr = J * w_jerk, Jl * w_jerk, Jm * w_jerk, Jr * w_jerk
        cost = float(rt @ rt + np.sum(ra * ra) + np.sum(rj * rj))
        D0 = np.zeros(m + 2)
        D1 = np.zeros(m + 1)
        D2 = np.zeros(m)
        gr = np.zeros(m + 2)
        D0[1:m + 1] += jt * jt
        gr[1:m + 1] += jt * rt
        D0[0:m + 1] += np.einsum("ij,ij->i", Ga, Ga)
        D0[1:m + 2] += np.einsum("ij,ij->i", Ka, Ka)
        D1[0:m + 1] += np.einsum("ij,ij->i", Ga, Ka)
        gr[0:m + 1] += np.einsum("ij,ij->i", Ga, ra)
        gr[1:m + 2] += np.einsum("ij,ij->i", Ka, ra)
        D0[0:m] += np.einsum("ij,ij->i", Jl, Jl)
        D0[1:m + 1] += np.einsum("ij,ij->i", Jm, Jm)
        D0[2:m + 2] += np.einsum("ij,ij->i", Jr, Jr)
        D1[0:m] += np.einsum("ij,ij->i", Jl, Jm)
        D1[1:m + 1] += np.einsum("ij,ij->i", Jm, Jr)
        D2[0:m] += np.einsum("ij,ij->i", Jl, Jr)
        gr[0:m] += np.einsum("ij,ij->i", Jl, rj)
        gr[1:m + 1] += np.einsum("ij,ij->i", Jm, rj)
        gr[2:m + 2] += np.einsum("ij,ij->i", Jr, rj)
        return cost, (D0[1:m + 1], D1[1:m], D2[1:m - 1]), gr[1:m + 1]

    @staticmethod
    def _band_mul(bands, y):
        d0, d1, d2 = bands
        out = d0 * y
        if d1.size:
            out[:-1] += d1 * y[1:]
            out[1:] += d1 * y[:-1]
        if d2.size:
            out[:-2] += d2 * y[2:]
            out[2:] += d2 * y[:-2]
        return out

    def objective(self, waypoints, dt_ref, step_durations, v_start=None) -> float:
        """This method's cost at ``step_durations`` (for checks)."""
        w, dt = check_chunk(waypoints, dt_ref)
        x = np.asarray(step_durations, dtype=float) / dt
        return self._terms(x, self._setup(w, dt, v_start))[0]

    def retime(self, waypoints, dt_ref, v_start=None) -> Retiming:
        """As ``RetimingMethod.retime``; ``v_start`` (n,) is the velocity the
        chunk is entered at (``boundary="reference"`` only; default the first
        step's reference velocity)."""
        return super().retime(waypoints, dt_ref, v_start=v_start)

    def _check_v_start(self, v_start, n: int):
        if v_start is None:
            return None
        if self.boundary == "free":
            raise RetimingError("v_start needs boundary='reference'")
        v_start = np.asarray(v_start, dtype=float)
        if v_start.shape != (n,) or not np.all(np.isfinite(v_start)):
            raise RetimingError(f"v_start must be {n} finite joint velocities, got {v_start!r}")
        return v_start

    def _constraints(self, dt_ref, lo_dt, hi_dt):
        """The QPs' linear constraints over ``x`` and the exact projection onto
        them: ``(A_pattern, Ax, l, u, project, note)``."""
        m = dt_ref.size
        lo, hi = lo_dt / dt_ref, hi_dt / dt_ref
        note = ""
        if self.keep_duration:
            t_ref = float(np.sum(dt_ref))
            total = float(np.clip(t_ref, np.sum(lo_dt), np.sum(hi_dt)))
            if total != t_ref:
                note = (f"kept duration {total:.6g} s, the nearest the dt bounds allow to the "
                        f"reference's {t_ref:.6g} s")
            A_pattern = self._patterns.get_pattern("identity_row", m)
            Ax = identity_row_data(dt_ref / total)
            l, u = np.append(lo, 1.0), np.append(hi, 1.0)

            def project(y):
                return _project_box_sum(y, lo, hi, dt_ref, total)
        else:
            A_pattern = self._patterns.get_pattern("diag", m)
            Ax = np.ones(m)
            l, u = lo, hi

            def project(y):
                return np.clip(y, lo, hi)
        return A_pattern, Ax, l, u, project, note

    def _solve(self, w, dt_ref, v_start=None):
        m = dt_ref.size
        c = self._setup(w, dt_ref, self._check_v_start(v_start, w.shape[1]))
        lo_dt, hi_dt = step_bounds(c["d"], self.limits)
        A_pattern, Ax, l, u, project, note = self._constraints(dt_ref, lo_dt, hi_dt)
        key = ("accel_sqp", m, self.keep_duration)
        P_pattern, gather = self._patterns.get_pattern("banded", m)

        x = project(np.ones(m))
        cost, bands, g = self._terms(x, c)
        mu = 1e-4 * max(1.0, float(np.max(bands[0])))
        status, it, y_dual = "max_iterations", 0, None
        for it in range(1, self.max_iterations + 1):
            damped = (bands[0] + mu, bands[1], bands[2])
            Px = np.concatenate(damped)[gather]
            q = g - self._band_mul(damped, x)
            try:
                sol = self.backend.solve(key, P_pattern, Px, q, A_pattern, Ax, l, u, x0=x, y0=y_dual)
            except SolverFailedError as e:  # x is feasible: hand it out, and say so
                status, note = "qp_failed", (note + "; " if note else "") + f"iteration {it}: {e}"
                break
            y_dual = sol.y
            y = project(sol.x)
            step = y - x
            if float(np.max(np.abs(step))) <= self.xtol:
                status = "solved"
                break
            new = self._terms(y, c)
            if self.trace is not None:
                self.trace.append({"iteration": it, "cost": cost, "new_cost": new[0], "mu": mu,
                                   "step": float(np.max(np.abs(step))), "qp_iterations": sol.iterations})
            predicted = -(2.0 * float(g @ step) + float(step @ self._band_mul(bands, step)))
            actual = cost - new[0]
            if actual > 0:
                x = y
                converged = actual <= self.ftol * max(cost, 1e-300)
                cost, bands, g = new
                ratio = actual / predicted if predicted > 0 else 0.0
                mu *= 1.0 / 3.0 if ratio > 0.75 else (2.0 if ratio < 0.25 else 1.0)
                if converged:
                    status = "solved"
                    break
            else:
                mu *= 4.0
                if mu > 1e12 * max(1.0, float(np.max(bands[0]))):
                    status = "solved"  # no descent direction left at this precision
                    break
        return {"step_durations": np.clip(dt_ref * x, lo_dt, hi_dt), "status": status, "iterations": it,
                "objective": cost, "note": note}

