"""The MPC's per-tick policy: solve, relax the deviation bound, fall back,
project (``rtvla.models.mpc``: "Infeasibility and priority"); the back-ends by name."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

# acados itself (an optional extra) is imported only when that back-end is built.
from rtvla.models.mpc.acados_backend import AcadosBackend
from rtvla.models.mpc.dense import DenseActiveSetBackend
from rtvla.models.mpc.failure import ERROR, TIMEOUT
from rtvla.models.mpc.osqp_backend import OsqpBackend
from rtvla.models.mpc.problem import FAILED, INFEASIBLE, OK, MpcLimits, MpcProblem

# Per-joint command codes of MpcController (and LagMpc's status).
CODE_OPTIMAL = 0          # the full QP's optimum
CODE_RELAXED = 1          # the QP's optimum without the deviation bound (the full QP was infeasible)
CODE_FALLBACK_INFEASIBLE = 2  # fallback: even the hard limits are infeasible over the horizon
CODE_FALLBACK_FAILED = 3  # fallback: the solver failed, hit its iteration cap or its time budget
CODE_HOLD = 4             # invalid input (non-finite reference or reading): braking hold (LagMpc)
CODE_PLAN = 5             # a tick between solves (solve_every > 1): the previous plan's next command


# ===================================================================== fallback

def _intersect(lo, hi, l2, h2):
    """Intersect [lo, hi] with [l2, h2] where that is non-empty; where it is
    empty, keep the point of [lo, hi] nearest to [l2, h2] (priority to the first)."""
    nl = np.maximum(lo, l2)
    nh = np.minimum(hi, h2)
    empty = nl > nh
    if np.any(empty):
        point = np.where(h2 < lo, lo, hi)  # [l2,h2] entirely below -> lo; entirely above -> hi
        nl = np.where(empty, point, nl)
        nh = np.where(empty, point, nh)
    return nl, nh


def priority_interval(y1, y2, limits_tick, q0=None):
    """The one-step set for ``y_0``, per joint: range, then velocity, then
    acceleration, then (if ``q0`` is given) the deviation bound, each honoured
    as far as those before it allow. Returns ``(lo, hi)``, each (n,)."""
    qmin, qmax, d, V, A = limits_tick
    lo, hi = qmin.copy(), qmax.copy()
    lo, hi = _intersect(lo, hi, y1 - V, y1 + V)
    ext = 2 * y1 - y2
    lo, hi = _intersect(lo, hi, ext - A, ext + A)
    if q0 is not None:
        lo, hi = _intersect(lo, hi, q0 - d, q0 + d)
    return lo, hi


def braking_speed(distance, A):
    """The largest step ``u >= 0`` (rad per tick) from which a command can
    still stop exactly ``distance`` (>= 0) ahead with steps changing by at most
    ``A`` per tick: the discrete-time bang-bang profile ``u, u - A, u - 2A, ...,
    r, 0`` whose last moving step ``r`` is exact (``0 < r <= A``).

    Why this and not the continuous rule ``v <= sqrt(2 A e)`` (or its
    ``-A/2 + sqrt(A^2/4 + 2 A e)`` variant): in discrete time those leave the
    last step or two onto the goal a fraction of a tick off the profile, and
    the snap onto the goal then exceeds ``A`` by up to 12.5 %. Here the
    distance covered from step ``u`` to rest is ``f(u) = u + sum_j max(u - jA, 0)``,
    continuous and increasing; ``u = f^-1(distance)``. On ``u in [kA, (k+1)A]``,
    ``f(u) = (k + 1) u - A k (k + 1) / 2``, so with ``k`` the largest integer
    with ``A k (k + 1) / 2 <= distance``, ``u = distance / (k + 1) + A k / 2``.
    Taking ``u`` leaves ``f(u) - u = f(u - A)`` to go, whose braking speed is
    exactly ``u - A``: so each later step may follow the profile within the
    acceleration limit, down to the exact last step, and any smaller step
    (capped by the velocity limit) leaves more room, never less."""
    x = np.maximum(distance, 0.0) / A
    k = np.floor(0.5 * (np.sqrt(1.0 + 8.0 * x) - 1.0))
    # Round-off in the square root can put k one off either way: correct it.
    k = np.where(0.5 * k * (k + 1.0) > x, k - 1.0, k)
    k = np.where(0.5 * (k + 1.0) * (k + 2.0) <= x, k + 1.0, k)
    return A * (x / (k + 1.0) + 0.5 * k)


def safe_step(target, y1, y2, limits_tick, q0=None) -> np.ndarray:
    """The fallback command: one rate-limited step from ``y_{-1}`` towards ``target``.

    The step is the braking speed towards the goal (``braking_speed``: the
    largest from which the command can still stop exactly on the goal with
    the acceleration limit), capped at the velocity limit, then projected onto
    ``priority_interval`` -- so it honours the range always and the velocity,
    acceleration and deviation limits whenever they can be honoured, in that
    order. ``target`` is clipped into the range first, so the fallback never
    steers at a limit. Driven alone tick after tick from a state that can stop
    inside the range, it keeps all three hard limits to rest on the goal."""
    qmin, qmax, d, V, A = limits_tick
    goal = np.clip(target, qmin, qmax)
    e = goal - y1
    y = y1 + np.sign(e) * np.minimum(braking_speed(np.abs(e), A), V)
    lo, hi = priority_interval(y1, y2, limits_tick, q0)
    return np.clip(y, lo, hi)


BACKENDS = ("dense", "osqp", "acados")


def make_backend(name: str, problem: MpcProblem, limits: MpcLimits, **options):
    """A back-end by name: ``dense``, ``osqp`` or ``acados`` (optional; raises
    ``ImportError`` with instructions when the package is missing)."""
    if name == "dense":
        return DenseActiveSetBackend(problem, limits, **options)
    if name == "osqp":
        return OsqpBackend(problem, limits, **options)
    if name == "acados":
        return AcadosBackend(problem, limits, **options)
    raise ValueError(f"unknown MPC back-end {name!r}; choose one of {BACKENDS}")


@dataclass
class MpcResult:
    """One tick's answer for n joints.

    Attributes:
        command: (n,) y_0, within limits (see the module docstring).
        plan: (n, N) the commands y_0..y_{N-1} (the fallback's plan holds its step).
        codes: (n,) ``CODE_*`` per joint.
        iterations: (n,) back-end iterations (both solves added).
        all_optimal: every code is ``CODE_OPTIMAL``.
        total_iterations: ``iterations.sum()``.
    """

    command: np.ndarray
    plan: np.ndarray
    codes: np.ndarray
    iterations: np.ndarray
    all_optimal: bool = False
    total_iterations: int = 0


class MpcController:
    """The MPC's per-tick logic: solve, relax, fall back, project (module docstring).

    Args:
        problem: the ``MpcProblem``.
        limits: ``MpcLimits``.
        backend: a back-end instance or name (``BACKENDS``).
        time_budget: wall-clock seconds a solve may take (None = no limit). A
            solve over budget is discarded for the fallback, as a real-time
            loop must; it makes results depend on the machine's load, so
            simulations leave it off and rely on the deterministic iteration cap.
        backend_options: passed to ``make_backend`` when ``backend`` is a name.
    """

    def __init__(self, problem: MpcProblem, limits: MpcLimits, backend="dense", time_budget=None,
                 **backend_options):
        self.problem = problem
        self.limits = limits
        self.backend = make_backend(backend, problem, limits, **backend_options) if isinstance(backend, str) \
            else backend
        self.time_budget = None if time_budget is None else float(time_budget)
        self.limits_tick = lt = limits.per_tick(problem.period)
        qmin, qmax, d, V, A = lt
        # One-step intervals of y_0 from (q0, y1, y2): columns
        # [y1 - V, 2 y1 - y2 - A, q_min, q0 - d | y1 + V, 2 y1 - y2 + A, q_max, q0 + d].
        self._E = np.array([[0, 0, 0, 1, 0, 0, 0, 1], [1, 2, 0, 0, 1, 2, 0, 0], [0, -1, 0, 0, 0, -1, 0, 0]], float)
        self._off = np.column_stack([-V, -A, qmin, -d, V, A, qmax, d])

    def reset(self) -> None:
        self.backend.reset()

    def step_bounds(self, P):
        """``(l0, h0, lh, hh)``: the interval of ``y_0`` with all four limits,
        and with the hard ones only (range, velocity, acceleration), per joint."""
        E = P[:, :3].dot(self._E)
        E += self._off
        lh = E[:, :3].max(axis=1)
        hh = E[:, 4:7].min(axis=1)
        return np.maximum(lh, E[:, 3]), np.minimum(hh, E[:, 7]), lh, hh

    def solve(self, P, fallback_target=None, failure: str = "") -> MpcResult:
        """Commands for parameter matrix ``P`` (n, N+4); ``fallback_target``
        (n,) is where a fallback joint steers (default ``r_0``). ``failure``
        (``rtvla.models.mpc.failure``): ``"error"`` -- the back-end call fails,
        ``"timeout"`` -- it answers too late for the tick; both give every
        joint the fallback (``CODE_FALLBACK_FAILED``)."""
        if self.time_budget is not None:
            t0 = time.perf_counter()
        be = self.backend
        exact = getattr(be, "y0_in_interval", False)
        if not exact:
            l0, h0, lh, hh = self.step_bounds(P)
        if failure == ERROR:
            # The call raised: no plan, no iterations; the warm start stays the last tick's.
            n = P.shape[0]
            Y, status, iters = np.zeros((n, self.problem.horizon)), np.full(n, FAILED), np.zeros(n, int)
        elif failure in ("", TIMEOUT):
            Y, status, iters = be.solve(P)
        else:
            raise ValueError(f"MpcController.solve: failure must be '', {ERROR!r} or {TIMEOUT!r}, got {failure!r}")
        over = failure == TIMEOUT or (self.time_budget is not None and time.perf_counter() - t0 > self.time_budget)
        if failure == ERROR or over:
            status = np.full(P.shape[0], FAILED)
        elif getattr(be, "last_all_ok", None) if exact else not status.any():
            # The common case: every joint at its optimum.
            y = Y[:, 0] if exact else np.minimum(np.maximum(Y[:, 0], l0), h0)
            if not exact:
                Y[:, 0] = y
            total = getattr(be, "last_total_iterations", None)
            return MpcResult(command=y, plan=Y, codes=np.zeros(P.shape[0], int), iterations=iters,
                             all_optimal=True, total_iterations=int(iters.sum()) if total is None else total)
        if exact:
            l0, h0, lh, hh = self.step_bounds(P)
        codes = np.zeros(P.shape[0], int)
        inf = status == INFEASIBLE
        if inf.any():
            Y2, st2, it2 = be.solve(P, relax=inf, which=inf)
            iters = iters + it2
            Y[inf] = Y2[inf]
            codes[inf] = np.where(st2[inf] == OK, CODE_RELAXED,
                                  np.where(st2[inf] == INFEASIBLE, CODE_FALLBACK_INFEASIBLE, CODE_FALLBACK_FAILED))
        codes[status == FAILED] = CODE_FALLBACK_FAILED
        lt = self.limits_tick
        q0, y1, y2 = P[:, 0], P[:, 1], P[:, 2]
        y = Y[:, 0].copy()
        fb = codes >= CODE_FALLBACK_INFEASIBLE
        if fb.any():
            target = P[:, 3] if fallback_target is None else fallback_target
            y[fb] = safe_step(target, y1, y2, lt, q0)[fb]
            Y[fb] = y[fb, None]
        # Final projection: never a command outside the limits (a no-op, to the
        # solver tolerance, for an optimum).
        lo, hi = priority_interval(y1, y2, lt)
        ok = codes == CODE_OPTIMAL
        lo = np.where(ok, l0, lo)
        hi = np.where(ok, h0, hi)
        y = np.clip(y, lo, hi)
        Y[:, 0] = y
        return MpcResult(command=y, plan=Y, codes=codes, iterations=iters, total_iterations=int(iters.sum()))
