"""An independent solve of the paper's MPC QP (tests only).

Written straight from the paper's formula, *uncondensed*: the decision
variables are ``y_0..y_{N-1}`` and ``q_0..q_N`` with the lag dynamics as
equality constraints, solved by Drake's Clarabel (an interior-point solver)
through a ``MathematicalProgram`` that is built once per ``(N, a, weights)``
and updated per problem. Shares no code with ``rtvla.models.mpc``.

An interior-point answer is only as accurate as its tolerances: on a flat
objective (small weights) a command 1e-5 off an active bound costs 1e-11. So
the answer is *polished*, as OSQP does: the constraints within 1e-6 of a bound
are taken as active and the KKT system of that equality-constrained QP is
solved exactly; the polished point replaces Clarabel's when it is feasible and
its multipliers have the right signs (``polished`` says whether it did).
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolutionResult, SolverOptions


class ReferenceQp:
    def __init__(self, N: int, a: float, weights):
        self.N, self.a = N, a
        w = weights
        nx = 2 * N + 1  # x = [y_0..y_{N-1}, q_0..q_N]
        Y = lambda k: k          # noqa: E731  index of y_k
        Q = lambda k: N + k      # noqa: E731  index of q_k
        rows, wts, kinds = [], [], []
        # residual rows as (coefficients over x, kind) where kind says what the
        # parameter part is; the residual is row . x - target
        def row(entries):
            r = np.zeros(nx)
            for i, v in entries:
                r[i] += v
            return r
        for k in range(N):
            rows.append(row([(Q(k), 1)])); wts.append(1.0); kinds.append(("r", k))
            rows.append(row([(Y(k), 1)])); wts.append(w.cmd); kinds.append(("r", k))
            rows.append(row([(Y(k), 1), (Q(k), -1)])); wts.append(w.lag); kinds.append(("0", k))
            d1 = [(Y(k), 1)] + ([(Y(k - 1), -1)] if k >= 1 else [])
            rows.append(row(d1)); wts.append(w.delta); kinds.append(("d1", k))
            d2 = [(Y(k), 1)] + ([(Y(k - 1), -2)] if k >= 1 else []) + ([(Y(k - 2), 1)] if k >= 2 else [])
            rows.append(row(d2)); wts.append(w.delta2); kinds.append(("d2", k))
        rows.append(row([(Q(N), 1)])); wts.append(w.terminal); kinds.append(("r", N))
        self.F = np.array(rows)
        self.W = np.array(wts)
        self.kinds = kinds
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(nx, "x")
        self.prog, self.x = prog, x
        Hq = 2 * self.F.T @ (self.W[:, None] * self.F)
        self.cost = prog.AddQuadraticCost(Hq, np.zeros(nx), x, is_convex=True)
        # dynamics: q_{k+1} - a q_k - (1-a) y_k = 0, and q_0 = q0
        A = []
        for k in range(N):
            A.append(row([(Q(k + 1), 1), (Q(k), -a), (Y(k), -(1 - a))]))
        A.append(row([(Q(0), 1)]))
        self.dyn = prog.AddLinearEqualityConstraint(np.array(A), np.zeros(N + 1), x)
        # inequalities: range (y), deviation y_k - q_k, velocity, acceleration
        G = []
        for k in range(N):
            G.append(row([(Y(k), 1)]))
        for k in range(N):
            G.append(row([(Y(k), 1), (Q(k), -1)]))
        for k in range(N):
            G.append(row([(Y(k), 1)] + ([(Y(k - 1), -1)] if k >= 1 else [])))
        for k in range(N):
            G.append(row([(Y(k), 1)] + ([(Y(k - 1), -2)] if k >= 1 else []) + ([(Y(k - 2), 1)] if k >= 2 else [])))
        self.G = np.array(G)
        self.ineq = prog.AddLinearConstraint(self.G, -np.ones(4 * N), np.ones(4 * N), x)
        self.solver = ClarabelSolver()
        self.options = SolverOptions()
        for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
            self.options.SetOption(ClarabelSolver.id(), name, 1e-10)
        self.options.SetOption(ClarabelSolver.id(), "max_iter", 400)

    def solve(self, q0, y1, y2, r, qmin, qmax, d, V, A, relax=False):
        """(status, y) with status 'ok' or 'infeasible' (or another SolutionResult name)."""
        N, a = self.N, self.a
        target = np.zeros(len(self.kinds))
        for i, (kind, k) in enumerate(self.kinds):
            if kind == "r":
                target[i] = r[k]
            elif kind == "d1" and k == 0:
                target[i] = y1
            elif kind == "d2" and k == 0:
                target[i] = 2 * y1 - y2
            elif kind == "d2" and k == 1:
                target[i] = -y1
        b = -2 * self.F.T @ (self.W * target)
        Hq = 2 * self.F.T @ (self.W[:, None] * self.F)
        self.cost.evaluator().UpdateCoefficients(Hq, b, 0.0, is_convex=True)
        beq = np.zeros(N + 1)
        beq[N] = q0
        self.dyn.evaluator().UpdateCoefficients(self.dyn.evaluator().GetDenseA(), beq)
        lo = np.concatenate([np.full(N, qmin), np.full(N, -np.inf if relax else -d), np.full(N, -V), np.full(N, -A)])
        hi = np.concatenate([np.full(N, qmax), np.full(N, np.inf if relax else d), np.full(N, V), np.full(N, A)])
        lo[2 * N] += y1
        hi[2 * N] += y1
        lo[3 * N] += 2 * y1 - y2
        hi[3 * N] += 2 * y1 - y2
        if N > 1:
            lo[3 * N + 1] -= y1
            hi[3 * N + 1] -= y1
        self.ineq.evaluator().UpdateLowerBound(lo)
        self.ineq.evaluator().UpdateUpperBound(hi)
        res = self.solver.Solve(self.prog, None, self.options)
        sr = res.get_solution_result()
        if sr == SolutionResult.kSolutionFound:
            x = res.GetSolution(self.x)
            xp = self._polish(x, Hq, b, beq, lo, hi)
            self.polished = xp is not None
            return "ok", (x if xp is None else xp)[:N]
        if sr == SolutionResult.kInfeasibleConstraints:
            return "infeasible", None
        return str(sr), None

    def _polish(self, x, Hq, b, beq, lo, hi, tol=1e-6):
        Aeq = self.dyn.evaluator().GetDenseA()
        g = self.G @ x
        act_lo = np.isfinite(lo) & (g - lo <= tol * (1 + np.abs(lo)))
        act_hi = np.isfinite(hi) & (hi - g <= tol * (1 + np.abs(hi))) & ~act_lo
        Ga = np.vstack([self.G[act_lo], self.G[act_hi]])
        ba = np.concatenate([lo[act_lo], hi[act_hi]])
        nx, ne, na = x.size, Aeq.shape[0], Ga.shape[0]
        K = np.zeros((nx + ne + na, nx + ne + na))
        K[:nx, :nx] = Hq
        K[:nx, nx:nx + ne] = Aeq.T
        K[nx:nx + ne, :nx] = Aeq
        K[:nx, nx + ne:] = Ga.T
        K[nx + ne:, :nx] = Ga
        rhs = np.concatenate([-b, beq, ba])
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            return None
        xp, lam = sol[:nx], sol[nx + ne:]
        # H x + b + Aeq' mu + Ga' lam = 0: a lower bound needs lam <= 0, an upper one lam >= 0.
        nl = int(act_lo.sum())
        if np.any(lam[:nl] > 1e-9) or np.any(lam[nl:] < -1e-9):
            return None
        gp = self.G @ xp
        if np.any(gp < lo - 1e-9) or np.any(gp > hi + 1e-9) or np.max(np.abs(Aeq @ xp - beq)) > 1e-9:
            return None
        return xp
