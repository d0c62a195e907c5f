"""QP back-ends of the retiming methods: ``min 1/2 x'Px + q'x  s.t.  l <= A x
<= u`` given as sparsity patterns and values, so that a back-end can set up
once per problem structure and afterwards only update numbers.

``OsqpBackend`` (OSQP: set up once per key, updated and warm-started) is the
one for real-time use; ``DrakeBackend`` (a ``MathematicalProgram``, rebuilt on
every call) is an independent check of it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, ScsSolver

from rtvla.models.retiming.errors import SolverFailedError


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
        solvers = {"clarabel": ClarabelSolver, "osqp": OsqpSolver, "scs": ScsSolver}
        if solver not in solvers:
            raise ValueError(f"DrakeBackend: solver must be one of {sorted(solvers)}, got {solver!r}")
        self.solver_name = solver
        self._solver = solvers[solver]()

    def solve(self, key, P_pattern, Px, q, A_pattern, Ax, l, u, x0=None, y0=None) -> QpSolution:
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

