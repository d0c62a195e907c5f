r"""Retiming: new step durations for a chunk's waypoints; the path is untouched.

A chunk is ``H`` waypoints ``s_0 .. s_{H-1}`` (an (H, n) array of joint
positions) and ``m = H - 1`` steps; step ``i`` runs from ``s_i`` to
``s_{i+1}`` and lasts ``dt_i``. Every method here returns a ``Retiming``: the
(m,) step durations, with the waypoints exactly as given. Only time changes
(paper, section 4.1), so real-time chunking's prefix matching is unaffected.
The retimed trajectory is the first-order hold through the waypoints at the
new times (``Retiming.trajectory``), which is how ``ChunkExecutor`` resamples
a ``TimedChunk`` onto its servo grid (``Retiming.resample`` does the same).

The inputs are the waypoints, the per-step *reference* durations
``dt_ref = dt_demo / speed_factors`` (``reference_durations``), and the
limits (``RetimingLimits``). Notation below: ``d_i = s_{i+1} - s_i`` (rad),
``z_i = 1 / dt_i``, ``v_i = d_i / dt_i`` the step's joint velocity.

Methods (``METHODS``, name -> class; a method object is called as
``method(waypoints, dt_demo, speed_factors)`` or ``method.retime(waypoints,
dt_ref)``; each object caches its own solvers, so give every user its own):

``uniform`` (``UniformSqueeze``) -- the baseline: ``dt_i = dt_ref_i``. It
    honours no limit.

``paper_qp`` (``PaperQp``) -- the paper's quadratic program (section 4.1), as
    written, over ``z``::

        min_z  lambda_time * sum_i (z_i - 1/dt_ref_i)^2
             + lambda_acc  * sum_{i=1}^{m-1} || (s_{i+1} + s_{i-1} - 2 s_i) z_i ||^2
        s.t.   1/dt_max <= z_i <= 1/dt_min,    |d_ij| z_i <= v_max_j  (all j)

    Its "acceleration" ``a_i = (s_{i+1} + s_{i-1} - 2 s_i) / dt_i`` is the
    path's second difference divided by *one* step duration: rad/s, not an
    acceleration (that would be ``/ dt^2``, with the durations on both sides
    of ``s_i``). Each ``a_i`` involves ``z_i`` only, so the QP is separable:
    it slows step ``i`` in proportion to the path's curvature at ``s_i``
    (``z_i = clip(lambda_time z_ref_i / (lambda_time + lambda_acc ||D2_i||^2))``,
    which ``PaperQp.closed_form`` computes), and it cannot move time from one
    part of the chunk to another. Solved with OSQP (``OsqpBackend``): set up
    once per chunk shape, then ``update`` + warm start per chunk. The
    velocity limit is folded into the upper bound of ``z_i`` (the same linear
    constraint, one row per step instead of one per joint). Scale matters:
    with positions in rad and DESIGN §5's weights, ``lambda_acc ||D2_i||^2``
    is ~1e-2 even at an abrupt move, so the durations change by under 1 %;
    the paper does not say its units (``analysis/bench_retimer.py`` also runs
    it as if in degrees).

``accel_sqp`` (``AccelSqp``) -- the same intent in physical units. Over the
    durations ``dt`` it minimises::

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

``toppra`` (``ToppraTimeOptimal``) -- the reference for how short the chunk
    can be: Drake's ``Toppra`` (time-optimal path parameterisation) on the
    C2 cubic spline through the waypoints over the waypoint index, under
    ``v_max`` and ``a_max`` and (``respect_dt_min``, default) ``dt >= dt_min``
    (a virtual joint equal to the path parameter, limited to ``1/dt_min``).
    It ignores ``dt_max``, the reference speeds and the lambdas, and its
    limits hold on the spline, not exactly on the waypoints' finite
    differences. It starts and ends at the reference speed where the limits
    allow it (else as fast as they allow, down to rest).

Bad input is a ``RetimingError`` (a ``ValueError``) naming the field, entry,
step or joint (and a QP solver that gives no answer, a ``SolverFailedError``): a chunk with fewer than 2 waypoints, a NaN or inf anywhere,
a non-positive reference duration, limits of the wrong size. Infeasible
limits for a chunk -- a step so long that ``v_max`` needs more than
``dt_max`` for it -- are an ``InfeasibleRetimingError`` naming the step and
joint. No method returns a NaN. A chunk whose steps have zero length (a
repeated waypoint, a chunk at rest) is fine: such a step has no velocity
limit and keeps its reference duration (``uniform``, the QPs, within the
``dt`` bounds) or runs at ``dt_min`` (``toppra``). With ``keep_duration``,
if the reference total lies outside ``[sum dt_lo, sum dt_hi]`` (e.g. a speed
factor beyond ``dt_min``), the nearest feasible total is kept instead and
``Retiming.note`` says so.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

# ----------------------------------------------------------------- errors


class RetimingError(ValueError):
    """A chunk, reference or limit that a retiming method cannot use."""


class InfeasibleRetimingError(RetimingError):
    """The limits cannot all hold for this chunk (e.g. ``v_max`` needs a step
    longer than ``dt_max``)."""


class SolverFailedError(RetimingError):
    """The QP solver returned no usable answer (e.g. OSQP hit its iteration cap)."""


# ----------------------------------------------------------------- limits

# DESIGN §5: the arm's public joint velocity limits.
DEFAULT_V_MAX = (3.14, 3.14, 3.14, 6.28, 6.28, 6.28)
# Not in DESIGN §5 (our choice; used by ``toppra`` as its limit and by
# ``accel_sqp`` as the unit of its acceleration term): full speed within about
# 0.1 s, and about half of what the effort limit gives joint 2 at HOME_Q
# ((18 N m - gravity) / M_22 ~ 59 rad/s^2).
DEFAULT_A_MAX = (30.0, 30.0, 30.0, 60.0, 60.0, 60.0)


def _per_joint(value, name: str):
    """``value`` as a tuple of floats > 0 (a scalar stays a 1-tuple), or None."""
    if value is None:
        return None
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.ndim != 1 or a.size < 1:
        raise RetimingError(f"RetimingLimits.{name} must be a number or a non-empty 1-D list, got {value!r}")
    bad = ~(np.isfinite(a) & (a > 0))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise RetimingError(f"RetimingLimits.{name}[{i}] must be a finite number > 0, got {float(a[i])!r}")
    return tuple(float(x) for x in a)


@dataclass(frozen=True)
class RetimingLimits:
    """Bounds and weights for the retiming methods, validated at construction.

    Args:
        dt_min: shortest step (s); DESIGN §5: 8 ms.
        dt_max: longest step (s); DESIGN §5: 25 ms.
        v_max: joint speed limits (rad/s), one per joint or one for all;
            ``None`` = no velocity limit. Default DESIGN §5 (the arm's 6 joints).
        a_max: joint acceleration limits (rad/s^2), one per joint or one for
            all; ``toppra``'s limit and ``accel_sqp``'s unit. ``None`` is
            allowed except for those two. Default: ``DEFAULT_A_MAX``.
        lambda_acc: weight of the acceleration term; DESIGN §5: 10.
        lambda_time: weight of the reference-speed term; DESIGN §5: 1.
        lambda_jerk: weight of ``accel_sqp``'s jerk term (not in the paper
            or DESIGN §5: our addition, see the module docstring).

    Raises ``RetimingError`` (a ``ValueError``) naming the field.
    """

    dt_min: float = 0.008
    dt_max: float = 0.025
    v_max: tuple | None = DEFAULT_V_MAX
    a_max: tuple | None = DEFAULT_A_MAX
    lambda_acc: float = 10.0
    lambda_time: float = 1.0
    lambda_jerk: float = 1.0

    def __post_init__(self):
        for name in ("dt_min", "dt_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise RetimingError(f"RetimingLimits.{name} must be a finite number > 0 s, got {v!r}")
        if self.dt_min > self.dt_max:
            raise RetimingError(f"RetimingLimits.dt_min ({self.dt_min!r} s) must not exceed "
                                f"dt_max ({self.dt_max!r} s)")
        for name in ("lambda_acc", "lambda_time", "lambda_jerk"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise RetimingError(f"RetimingLimits.{name} must be a finite number >= 0, got {v!r}")
        if self.lambda_acc == 0 and self.lambda_time == 0:
            raise RetimingError("RetimingLimits.lambda_time and lambda_acc must not both be 0")
        object.__setattr__(self, "v_max", _per_joint(self.v_max, "v_max"))
        object.__setattr__(self, "a_max", _per_joint(self.a_max, "a_max"))
        for name in ("dt_min", "dt_max", "lambda_acc", "lambda_time", "lambda_jerk"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def _vector(self, name: str, n: int, required: bool = False) -> np.ndarray:
        v = getattr(self, name)
        if v is None:
            if required:
                raise RetimingError(f"RetimingLimits.{name} is required by this method, got None")
            return np.full(n, np.inf)
        if len(v) == 1:
            return np.full(n, v[0])
        if len(v) != n:
            raise RetimingError(f"RetimingLimits.{name} has {len(v)} entries but the chunk has {n} joints")
        return np.asarray(v, dtype=float)

    def v_max_for(self, n: int) -> np.ndarray:
        """(n,) velocity limits (inf where there is none); read-only."""
        cache = self.__dict__.setdefault("_cache", {})
        v = cache.get(("v_max", n))
        if v is None:
            v = cache[("v_max", n)] = self._vector("v_max", n)
            v.setflags(write=False)
        return v

    def a_max_for(self, n: int) -> np.ndarray:
        """(n,) acceleration limits; ``RetimingError`` if ``a_max`` is None."""
        return self._vector("a_max", n, required=True)


# ----------------------------------------------------------------- result


def _frozen(x) -> np.ndarray:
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
        object.__setattr__(self, "step_durations", _frozen(self.step_durations))
        if self.waypoints is not None:
            w = self.waypoints
            if not (isinstance(w, np.ndarray) and not w.flags.writeable):
                w = _frozen(w)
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
        from pydrake.trajectories import PiecewisePolynomial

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


def linear_resample(times: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (H, c) at increasing ``times`` (H,)
    onto ``grid`` (K,), held constant outside ``[times[0], times[-1]]``;
    ``H >= 2`` (a ValueError otherwise)."""
    if times.size < 2:
        raise ValueError(f"linear_resample: needs at least 2 samples to interpolate between, got {times.size}")
    # Once per chunk on the executor's splice, so written for small arrays,
    # where numpy's per-call overhead is most of the cost: in-place
    # np.maximum/np.minimum rather than np.clip (whose Python-level wrapper
    # costs more than the arithmetic), ``take`` rather than fancy indexing,
    # and the steps' differences formed once per waypoint rather than
    # gathered twice per sample. The values are the same to the bit
    # (``values[1:] - values[:-1]`` is what ``np.diff`` computes; clipping is
    # a max then a min).
    idx = np.searchsorted(times, grid, side="right") - 1
    np.maximum(idx, 0, out=idx)
    np.minimum(idx, times.size - 2, out=idx)
    t0 = times.take(idx)
    a = (grid - t0) / (times.take(idx + 1) - t0)
    np.maximum(a, 0.0, out=a)
    np.minimum(a, 1.0, out=a)
    return values.take(idx, axis=0) + a[:, None] * (values[1:] - values[:-1]).take(idx, axis=0)


# -------------------------------------------------------------- validation


def reference_durations(dt_demo: float, speed_factors) -> np.ndarray:
    """Per-step reference durations ``dt_demo / speed_factors`` (s), validated."""
    f = np.asarray(speed_factors, dtype=float)
    if f.ndim != 1 or f.size < 1:
        raise RetimingError(f"speed_factors must be a non-empty 1-D array, got shape {f.shape}")
    # The checks below run once per chunk: ``.all()`` on the test itself is a
    # few microseconds cheaper than ``np.any`` of its negation (a Python-level
    # wrapper); the entry at fault is looked for only when there is one.
    ok = np.isfinite(f) & (f > 0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise RetimingError(f"speed_factors[{i}] must be a finite number > 0, got {float(f[i])!r}")
    if not (np.isfinite(dt_demo) and dt_demo > 0):
        raise RetimingError(f"dt_demo must be a finite number > 0 s, got {dt_demo!r}")
    return dt_demo / f


def _check_waypoints(waypoints) -> np.ndarray:
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] < 1:
        raise RetimingError(f"waypoints must be an (H, n) array with H >= 2 and n >= 1, got shape {w.shape}"
                            + (": a single waypoint has no step to time" if w.ndim == 2 and w.shape[0] == 1 else ""))
    if not np.isfinite(w).all():
        i, j = (int(x) for x in np.argwhere(~np.isfinite(w))[0])
        raise RetimingError(f"waypoints[{i}, {j}] is {float(w[i, j])!r}, not a finite position")
    return w


def check_chunk(waypoints, dt_ref) -> tuple[np.ndarray, np.ndarray]:
    """``(waypoints (H, n), dt_ref (H-1,))`` as float arrays, or a ``RetimingError``
    naming the first entry that cannot be used."""
    w = _check_waypoints(waypoints)
    dt = np.asarray(dt_ref, dtype=float)
    if dt.shape != (w.shape[0] - 1,):
        raise RetimingError(f"dt_ref (speed_factors) must have H-1 = {w.shape[0] - 1} entries, got shape {dt.shape}")
    ok = np.isfinite(dt) & (dt > 0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise RetimingError(f"dt_ref[{i}] is {float(dt[i])!r}, not a finite duration > 0 s")
    return w, dt


def _step_bounds(d: np.ndarray, limits: RetimingLimits) -> tuple[np.ndarray, np.ndarray]:
    """(m,) lower and upper bounds on each step's duration: ``[max(dt_min,
    max_j |d_ij| / v_max_j), dt_max]``; ``InfeasibleRetimingError`` if empty."""
    n = d.shape[1]
    need = np.abs(d) / limits.v_max_for(n)  # (m, n) seconds each joint needs
    v_lo = need.max(axis=1)
    lo = np.maximum(limits.dt_min, v_lo)
    hi = np.full(d.shape[0], limits.dt_max)
    if v_lo.max() > limits.dt_max * (1 + 1e-12):
        i = int(np.flatnonzero(v_lo > limits.dt_max * (1 + 1e-12))[0])
        j = int(np.argmax(need[i]))
        raise InfeasibleRetimingError(
            f"infeasible limits: step {i} moves joint {j} by {d[i, j]:+.6g} rad; at v_max[{j}] = "
            f"{limits.v_max_for(n)[j]:g} rad/s it needs {v_lo[i] * 1e3:.4g} ms, more than "
            f"dt_max = {limits.dt_max * 1e3:g} ms")
    return np.minimum(lo, hi), hi


# ---------------------------------------------------------- QP back-ends


@dataclass
class QpSolution:
    """``x``: primal solution; ``y``: constraint multipliers (OSQP's sign
    convention: ``P x + q + A^T y = 0``, ``y > 0`` at an upper bound);
    ``status``; ``iterations``; ``solve_time`` (s, the solver's own)."""

    x: np.ndarray
    y: np.ndarray
    status: str
    iterations: int
    solve_time: float


class QpBackend:
    """Solves ``min 1/2 x'Px + q'x  s.t.  l <= A x <= u``.

    ``key`` names a problem structure. ``P_pattern`` (upper triangle) and
    ``A_pattern`` are CSC matrices giving the sparsity pattern (their values
    are ignored); ``Px`` and ``Ax`` are the values, in the patterns' storage
    order. For one key every call passes the same patterns, so a back-end may
    set up once per key and afterwards only update numbers.
    """

    name = "base"

    def solve(self, key, P_pattern: sp.csc_matrix, Px: np.ndarray, q: np.ndarray, A_pattern: sp.csc_matrix,
              Ax: np.ndarray, l: np.ndarray, u: np.ndarray,
              x0: np.ndarray | None = None, y0: np.ndarray | None = None) -> QpSolution:
        raise NotImplementedError


def _with_data(pattern: sp.csc_matrix, data: np.ndarray) -> sp.csc_matrix:
    return sp.csc_matrix((np.asarray(data, dtype=float), pattern.indices, pattern.indptr), shape=pattern.shape)


class OsqpBackend(QpBackend):
    """OSQP (the ``osqp`` package): ``setup`` once per key, then ``update``
    (q, l, u, Px, and Ax if it changed) and warm start from ``x0``/``y0``
    (else from the key's previous solution, OSQP's default).

    Args:
        eps_abs, eps_rel: OSQP's tolerances (the problems here are scaled so
            that the variables are about 1).
        polish: refine the ADMM answer on its active set (off by default:
            it prints to stdout in osqp 1.x, and the tolerances suffice).
        max_iter: OSQP's iteration cap.
    """

    name = "osqp"

    def __init__(self, eps_abs: float = 1e-7, eps_rel: float = 1e-7, polish: bool = False, max_iter: int = 20000):
        self.settings = dict(eps_abs=eps_abs, eps_rel=eps_rel, polishing=polish, max_iter=max_iter,
                             verbose=False, warm_starting=True)
        self._solvers: dict = {}
        self.setups = 0  # how many times a solver was set up (once per key)

    def solve(self, key, P_pattern, Px, q, A_pattern, Ax, l, u, x0=None, y0=None) -> QpSolution:
        entry = self._solvers.get(key)
        if entry is None:
            import osqp

            solver = osqp.OSQP()
            solver.setup(_with_data(P_pattern, Px), q, _with_data(A_pattern, Ax), l, u, **self.settings)
            self.setups += 1
            entry = self._solvers[key] = [solver, Ax]
        else:
            solver, a_data = entry
            if Ax is a_data or np.array_equal(a_data, Ax):
                solver.update(q=q, l=l, u=u, Px=Px)
            else:
                solver.update(q=q, l=l, u=u, Px=Px, Ax=Ax)
                entry[1] = Ax
            if x0 is not None or y0 is not None:
                solver.warm_start(x=x0, y=y0)
        res = entry[0].solve(raise_error=False)
        status = str(res.info.status)
        x = np.asarray(res.x, dtype=float)
        if status not in ("solved", "solved inaccurate") or not np.all(np.isfinite(x)):
            raise SolverFailedError(f"OSQP could not solve the retiming QP: status {status!r}")
        return QpSolution(x=x, y=np.asarray(res.y, dtype=float), status=status.replace(" ", "_"),
                          iterations=int(res.info.iter), solve_time=float(res.info.solve_time))


class DrakeBackend(QpBackend):
    """A Drake ``MathematicalProgram`` solved by a Drake solver (default
    Clarabel, an interior-point method): rebuilt on every call, so slow. An
    independent check of ``OsqpBackend``, not for real-time use."""

    name = "drake"

    def __init__(self, solver: str = "clarabel"):
        from pydrake.solvers import ClarabelSolver, OsqpSolver, ScsSolver

        solvers = {"clarabel": ClarabelSolver, "osqp": OsqpSolver, "scs": ScsSolver}
        if solver not in solvers:
            raise ValueError(f"DrakeBackend: solver must be one of {sorted(solvers)}, got {solver!r}")
        self.solver_name = solver
        self._solver = solvers[solver]()

    def solve(self, key, P_pattern, Px, q, A_pattern, Ax, l, u, x0=None, y0=None) -> QpSolution:
        from pydrake.solvers import MathematicalProgram

        Pd = _with_data(P_pattern, Px).toarray()
        Pd = Pd + np.triu(Pd, 1).T
        Ad = _with_data(A_pattern, Ax).toarray()
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(Pd.shape[0], "x")
        prog.AddQuadraticCost(Pd, q, x, is_convex=True)
        binding = prog.AddLinearConstraint(Ad, l, u, x)
        t0 = time.perf_counter()
        result = self._solver.Solve(prog)
        elapsed = time.perf_counter() - t0
        if not result.is_success():
            raise SolverFailedError(f"{self.solver_name} could not solve the retiming QP: "
                                    f"{result.get_solution_result()}")
        # Drake's dual of l <= Ax <= u is >= 0 at the lower bound; OSQP's is the opposite sign.
        y = -np.asarray(result.GetDualSolution(binding), dtype=float)
        return QpSolution(x=np.asarray(result.GetSolution(x), dtype=float), y=y, status="solved",
                          iterations=0, solve_time=elapsed)


def _diag_pattern(m: int) -> sp.csc_matrix:
    """Sparsity pattern of an m x m diagonal matrix (data: the diagonal)."""
    return sp.csc_matrix((np.ones(m), np.arange(m), np.arange(m + 1)), shape=(m, m))


def _banded_pattern(m: int, b: int = 2) -> tuple[sp.csc_matrix, np.ndarray]:
    """Pattern of the upper triangle of an m x m symmetric band matrix of
    half-bandwidth ``b``, and the gather index that turns
    ``concatenate([diag, sup1, sup2, ...])`` into its data (column by column,
    rows ascending)."""
    offsets = np.cumsum([0] + [max(0, m - k) for k in range(b + 1)])  # start of band k in the concatenation
    rows, gather, indptr = [], [], [0]
    for c in range(m):
        for r in range(max(0, c - b), c + 1):
            k = c - r
            rows.append(r)
            gather.append(offsets[k] + r)
        indptr.append(len(rows))
    pattern = sp.csc_matrix((np.ones(len(rows)), np.array(rows, dtype=np.int64), np.array(indptr)), shape=(m, m))
    return pattern, np.array(gather, dtype=np.int64)


def _identity_row_pattern(m: int) -> sp.csc_matrix:
    """Pattern of ``[I_m; row]``; data order ``[1, row_0, 1, row_1, ...]``."""
    indices = np.empty(2 * m, dtype=np.int64)
    indices[0::2] = np.arange(m)
    indices[1::2] = m
    return sp.csc_matrix((np.ones(2 * m), indices, np.arange(0, 2 * m + 1, 2)), shape=(m + 1, m))


def _identity_row_data(row: np.ndarray) -> np.ndarray:
    data = np.ones(2 * row.size)
    data[1::2] = row
    return data


class _Patterns(dict):
    """Sparsity patterns by (kind, m), built once."""

    def get_pattern(self, kind: str, m: int) -> sp.csc_matrix:
        key = (kind, m)
        p = self.get(key)
        if p is None:
            p = self[key] = {"diag": _diag_pattern, "banded": _banded_pattern,
                             "identity_row": _identity_row_pattern}[kind](m)
        return p


# ----------------------------------------------------------------- methods


class RetimingMethod:
    """A retiming method: ``retime(waypoints, dt_ref) -> Retiming``.

    Args:
        limits: ``RetimingLimits`` (default: DESIGN §5's).
    """

    name = "base"

    def __init__(self, limits: RetimingLimits | None = None):
        if limits is None:
            limits = RetimingLimits()
        if not isinstance(limits, RetimingLimits):
            raise RetimingError(f"{type(self).__name__}: limits must be a RetimingLimits, got {type(limits).__name__}")
        self.limits = limits

    def __call__(self, waypoints, dt_demo: float, speed_factors) -> Retiming:
        """Retime with reference durations ``dt_demo / speed_factors``."""
        w = _check_waypoints(waypoints)
        return self.retime(w, reference_durations(dt_demo, speed_factors))

    def retime(self, waypoints, dt_ref, **options) -> Retiming:
        """New step durations for ``waypoints`` (H, n) given the per-step
        reference durations ``dt_ref`` (H-1,) in seconds."""
        t0 = time.perf_counter()
        w, dt = check_chunk(waypoints, dt_ref)
        w = _frozen(w)
        fields = self._solve(w, dt, **options)
        fields.setdefault("status", "solved")
        out = Retiming(method=self.name, waypoints=w, solve_time=time.perf_counter() - t0, **fields)
        if not (np.isfinite(out.step_durations) & (out.step_durations > 0)).all():  # never hand out a NaN
            raise RetimingError(f"{self.name}: produced invalid step durations {out.step_durations!r}")
        return out

    def _solve(self, w: np.ndarray, dt_ref: np.ndarray) -> dict:
        raise NotImplementedError


class UniformSqueeze(RetimingMethod):
    """The baseline: ``dt_i = dt_ref_i`` (limits are not applied)."""

    name = "uniform"

    def _solve(self, w, dt_ref):
        return {"step_durations": dt_ref}


def uniform_squeeze(waypoints, dt_demo: float, speed_factors) -> Retiming:
    """The baseline: step i lasts ``dt_demo / speed_factors[i]``.

    Args:
        waypoints: (H, n) joint positions (finite; only checked, not used).
        dt_demo: demonstration step (s).
        speed_factors: (H-1,) per-step speed-up factors (> 0).
    """
    return UniformSqueeze()(waypoints, dt_demo, speed_factors)


class PaperQp(RetimingMethod):
    """The paper's QP over inverse step durations (see the module docstring).

    Variables are ``x_i = z_i * dt_ref_i`` (1 = the reference speed) so the
    problem is well scaled for OSQP whatever the speed. One OSQP solver per
    step count ``m`` (set up on first use, then updated).

    Args:
        limits: ``RetimingLimits`` (``a_max`` unused).
        backend: a ``QpBackend`` (default a new ``OsqpBackend``).
    """

    name = "paper_qp"

    def __init__(self, limits: RetimingLimits | None = None, backend: QpBackend | None = None):
        super().__init__(limits)
        self.backend = backend if backend is not None else OsqpBackend()
        self._patterns = _Patterns()
        self._ones = {}

    def problem(self, w: np.ndarray, dt_ref: np.ndarray):
        """The QP in OSQP form for a validated chunk, over ``x = z * dt_ref``:
        ``(P_diag, q, l, u, scale, (dt_lo, dt_hi))`` with ``P = diag(P_diag)``,
        ``A = I``; the paper's objective is ``scale * (1/2 x'Px + q'x) +
        lambda_time * sum(z_ref^2)``; ``dt_lo, dt_hi`` the step bounds (s)."""
        L = self.limits
        d = np.diff(w, axis=0)
        lo_dt, hi_dt = _step_bounds(d, L)
        m = dt_ref.size
        c = np.zeros(m)
        if m > 1:
            d2 = w[2:] + w[:-2] - 2 * w[1:-1]  # at waypoints 1 .. H-2, i.e. steps 1 .. m-1
            c[1:] = np.einsum("ij,ij->i", d2, d2)
        zr2 = 1.0 / dt_ref**2
        scale = 2.0 * float(np.mean(zr2))
        # lambda_time zr^2 (x - 1)^2 + lambda_acc c zr^2 x^2  =  scale (1/2 P x^2 + q x) + const
        p_diag = 2.0 * (L.lambda_time + L.lambda_acc * c) * zr2 / scale
        q = -2.0 * L.lambda_time * zr2 / scale
        return p_diag, q, dt_ref / hi_dt, dt_ref / lo_dt, scale, (lo_dt, hi_dt)

    def objective(self, w: np.ndarray, dt_ref: np.ndarray, step_durations: np.ndarray) -> float:
        """The paper's cost at ``step_durations``."""
        L = self.limits
        z, zr = 1.0 / np.asarray(step_durations, dtype=float), 1.0 / dt_ref
        d2 = w[2:] + w[:-2] - 2 * w[1:-1]
        return float(L.lambda_time * np.sum((z - zr) ** 2)
                     + L.lambda_acc * np.sum(np.einsum("ij,ij->i", d2, d2) * z[1:] ** 2))

    def closed_form(self, waypoints, dt_ref) -> np.ndarray:
        """The exact minimiser (the QP is separable), as step durations."""
        w, dt = check_chunk(waypoints, dt_ref)
        p_diag, q, l, u, _, _ = self.problem(w, dt)
        x = np.clip(-q / p_diag, l, u)
        return dt / x

    def _solve(self, w, dt_ref):
        p_diag, q, l, u, scale, (lo_dt, hi_dt) = self.problem(w, dt_ref)
        m = dt_ref.size
        pattern = self._patterns.get_pattern("diag", m)
        ones = self._ones.get(m)
        if ones is None:
            ones = self._ones[m] = np.ones(m)
        sol = self.backend.solve(("paper_qp", m), pattern, p_diag, q, pattern, ones, l, u)
        # OSQP meets the bounds to its tolerance; make them exact.
        dt = np.clip(dt_ref / np.clip(sol.x, l, u), lo_dt, hi_dt)
        return {"step_durations": dt, "status": sol.status, "iterations": sol.iterations,
                "objective": self.objective(w, dt_ref, dt)}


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
        self._patterns = _Patterns()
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

    def _solve(self, w, dt_ref, v_start=None):
        L = self.limits
        n = w.shape[1]
        m = dt_ref.size
        if v_start is not None:
            if self.boundary == "free":
                raise RetimingError("v_start needs boundary='reference'")
            v_start = np.asarray(v_start, dtype=float)
            if v_start.shape != (n,) or not np.all(np.isfinite(v_start)):
                raise RetimingError(f"v_start must be {n} finite joint velocities, got {v_start!r}")
        c = self._setup(w, dt_ref, v_start)
        lo_dt, hi_dt = _step_bounds(c["d"], L)
        lo, hi = lo_dt / dt_ref, hi_dt / dt_ref
        note = ""
        if self.keep_duration:
            t_ref = float(np.sum(dt_ref))
            total = float(np.clip(t_ref, np.sum(lo_dt), np.sum(hi_dt)))
            if total != t_ref:
                note = (f"kept duration {total:.6g} s, the nearest the dt bounds allow to the "
                        f"reference's {t_ref:.6g} s")
            A_pattern = self._patterns.get_pattern("identity_row", m)
            Ax = _identity_row_data(dt_ref / total)
            l, u = np.append(lo, 1.0), np.append(hi, 1.0)

            def project(y):
                return _project_box_sum(y, lo, hi, dt_ref, total)
        else:
            A_pattern = self._patterns.get_pattern("diag", m)
            Ax = np.ones(m)
            l, u = lo, hi

            def project(y):
                return np.clip(y, lo, hi)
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
    docstring. About 50-100 ms per 50-waypoint chunk: a reference, not a
    real-time method.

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
            from pydrake.multibody.plant import MultibodyPlant
            from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia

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
        from pydrake.trajectories import PiecewisePolynomial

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
        from pydrake.multibody.optimization import Toppra

        for attempt in range(12):
            scale = 0.5**attempt if attempt < 11 else 0.0
            toppra = Toppra(path, self._plant(coords.shape[1]), grid)
            toppra.AddJointVelocityLimit(-vel, vel)
            toppra.AddJointAccelerationLimit(-acc, acc)
            traj = toppra.SolvePathParameterization(ends[0] * scale, ends[1] * scale)
            if traj is not None:
                return traj, scale
        return None


METHODS: dict[str, type[RetimingMethod]] = {
    "uniform": UniformSqueeze,
    "paper_qp": PaperQp,
    "accel_sqp": AccelSqp,
    "toppra": ToppraTimeOptimal,
}
"""Method name -> class; ``METHODS[name](limits=..., **options)`` makes one."""


def make_method(name: str, limits: RetimingLimits | None = None, **options) -> RetimingMethod:
    """A new method object by name; ``ValueError`` naming an unknown method or option."""
    if name not in METHODS:
        raise RetimingError(f"unknown retiming method {name!r}; the methods are {sorted(METHODS)}")
    try:
        return METHODS[name](limits=limits, **options)
    except TypeError as e:
        raise RetimingError(f"retiming method {name!r}: {e}") from None
