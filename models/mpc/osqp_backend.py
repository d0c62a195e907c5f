"""The OSQP back-end of the MPC: one OSQP problem per joint, built once,
updated and warm-started every tick."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import osqp
from scipy import sparse

from rtvla.models.mpc.problem import FAILED, INFEASIBLE, MpcLimits, MpcProblem


class _Discard(io.TextIOBase):
    """A stdout that drops what it is given."""

    def write(self, text: str) -> int:
        return len(text)


# OSQP 1.x prints "Polishing not needed - no active set detected at optimal
# point" (through Python's sys.stdout) even with verbose=False, once per solve
# that has no active constraint: thousands of lines in a short episode. Its
# solves run with sys.stdout pointed here (a swap of one attribute per tick).
_QUIET = _Discard()


class OsqpBackend:
    """OSQP, one problem per joint, built once, updated and warm-started.

    Args:
        problem, limits: as for ``DenseActiveSetBackend``.
        eps: OSQP's absolute and relative tolerances. Polishing (an
            active-set KKT solve after ADMM) makes the answer exact when it
            succeeds, which it does on nearly every tick; when it does not,
            the answer is eps-accurate (on a 3x episode's 15,000 joint
            problems: max |y_0 - y_0(dense)| = 1.4e-6 with 1e-6; tighter eps
            made ADMM hit its iteration cap on a few).
        max_iter: OSQP's iteration cap. A capped solve whose polish succeeded
            and whose answer is feasible (to 1e-6) is accepted.
    """

    name = "osqp"

    def __init__(self, problem: MpcProblem, limits: MpcLimits, eps: float = 1e-6, max_iter: int = 20000):
        self.problem = pr = problem
        self.limits = limits
        self.num_joints = n = limits.num_joints
        self._lt = limits.per_tick(pr.period)
        self._lo, self._hi = pr.bounds(self._lt)
        self._lo_rel, self._hi_rel = pr.bounds(self._lt, np.ones(n, bool))
        self._KgT = np.ascontiguousarray(pr.Kg.T)
        self._CpT = np.ascontiguousarray(pr.Cp.T)
        Pm = sparse.csc_matrix(np.triu(pr.H))
        Am = sparse.csc_matrix(pr.C)
        self._osqp = osqp
        self._solvers = []
        zeros = np.zeros(pr.horizon)
        for j in range(n):
            s = osqp.OSQP()
            s.setup(Pm, zeros, Am, self._lo[j], self._hi[j], verbose=False, eps_abs=eps, eps_rel=eps,
                    eps_prim_inf=1e-7, eps_dual_inf=1e-7, polishing=True, polish_refine_iter=5, max_iter=max_iter,
                    warm_starting=True, adaptive_rho=True, check_termination=10)
            self._solvers.append(s)
        S = osqp.SolverStatus
        self._ok = {S.OSQP_SOLVED}
        self._inf = {S.OSQP_PRIMAL_INFEASIBLE, S.OSQP_PRIMAL_INFEASIBLE_INACCURATE}
        self._cap = {S.OSQP_MAX_ITER_REACHED}
        self.last_iterations = np.zeros(n, int)

    def reset(self) -> None:
        pass

    def solve(self, P, relax=None, which=None, y0_bounds=None):
        n = P.shape[0]
        N = self.problem.horizon
        G = P @ self._KgT
        CP = P @ self._CpT
        Y = np.zeros((n, N))
        status = np.zeros(n, int)
        iters = np.zeros(n, int)
        with contextlib.redirect_stdout(_QUIET):
            self._solve_joints(P, G, CP, Y, status, iters, relax, which)
        self.last_iterations = iters
        return Y, status, iters

    def _solve_joints(self, P, G, CP, Y, status, iters, relax, which) -> None:
        """Each joint's QP into ``Y``, ``status``, ``iters`` (in place)."""
        for j in range(P.shape[0]):
            if which is not None and not which[j]:
                continue
            rel = relax is not None and relax[j]
            lo = (self._lo_rel if rel else self._lo)[j] - CP[j]
            hi = (self._hi_rel if rel else self._hi)[j] - CP[j]
            s = self._solvers[j]
            s.update(q=G[j], l=lo, u=hi)
            res = s.solve(raise_error=False)
            st = res.info.status_val
            iters[j] = res.info.iter
            if st in self._ok:
                Y[j] = res.x
            elif st in self._cap and res.info.status_polish == 1 and res.x is not None and \
                    np.all(self.problem.C @ res.x >= lo - 1e-6) and np.all(self.problem.C @ res.x <= hi + 1e-6):
                Y[j] = res.x
            elif st in self._inf:
                status[j] = INFEASIBLE
            else:
                status[j] = FAILED
