"""The default MPC back-end: a Goldfarb-Idnani dual active-set method on the
condensed QP, batched over joints; its inner loop in numpy here, or in C
(``rtvla.models.mpc.c_kernel``), the same algorithm."""

from __future__ import annotations

import math

import numpy as np

from rtvla.models.mpc import c_kernel
from rtvla.models.mpc.problem import ACC, DEV, FAILED, INFEASIBLE, OK, RANGE, VEL, MpcLimits, MpcProblem


class DenseActiveSetBackend:
    """Goldfarb-Idnani dual active-set solver on the condensed QP, batched over joints.

    Range-space form: with ``S = C H^-1 C'`` precomputed, every quantity the
    method needs lives in constraint space (length 4N), and the active set's
    ``(N_A' H^-1 N_A)^-1`` is kept by bordering / Schur downdates in
    preallocated buffers. It starts from the previous tick's active set
    shifted by one step when that set is dual feasible (multipliers >= 0;
    negative ones are dropped; the inverses of recent sets are cached), else
    from the unconstrained optimum, and stops at a KKT point: all constraints
    within ``tol`` and all multipliers >= 0 -- the exact optimum of the
    strictly convex QP. Infeasibility is detected exactly (a violated
    constraint whose normal is a combination of active ones with no
    multiplier left to give). The unconstrained optimum and its feasibility
    check are batched over the joints (two matrix products); only joints with
    a violated constraint enter the active-set loop.

    Row 0 of the deviation, velocity and acceleration blocks constrains
    ``y_0`` alone, like range row 0: the four are merged into one interval on
    range row 0 (so the method never sees four parallel normals).

    The warm start is a cache of this object: it changes the work, never the
    answer (to ``tol``).

    Args:
        problem: the ``MpcProblem``.
        limits: ``MpcLimits`` (n joints).
        tol: primal feasibility tolerance (rad).
        max_iterations: per joint and tick; beyond it the joint's status is FAILED.
        cache_size: active sets whose inverse is kept.
    """

    name = "dense"
    y0_in_interval = True  # an OK joint's y_0 is inside its merged interval exactly

    def __init__(self, problem: MpcProblem, limits: MpcLimits, tol: float = 1e-9, max_iterations: int = 200,
                 cache_size: int = 4096, kernel: str = "auto"):
        self.problem = pr = problem
        self.limits = limits
        self.num_joints = n = limits.num_joints
        self.tol = float(tol)
        self.max_iterations = int(max_iterations)
        self.cache_size = int(cache_size)
        N = self._N = pr.horizon
        m4 = self._m4 = 4 * N
        self._lt = limits.per_tick(pr.period)
        S = pr.C @ pr.Hinv @ pr.C.T
        self.S = np.ascontiguousarray(0.5 * (S + S.T))
        self._HCT = np.ascontiguousarray((pr.Hinv @ pr.C.T).T)  # row i = H^-1 C_i'
        self._diagS = np.diag(self.S).copy()
        r0 = [DEV * N, VEL * N, ACC * N]
        # Constant bounds per joint; row 0 of every block is left out here
        # (never flagged) and checked through the merged y_0 interval.
        for relaxed in (False, True):
            lo, hi = pr.bounds(self._lt, np.full(n, relaxed))
            lo[:, r0] = -np.inf
            hi[:, r0] = np.inf
            fin = np.isfinite(lo)
            with np.errstate(invalid="ignore"):
                mid = np.where(fin, 0.5 * (lo + hi), 0.0)
                half = np.where(fin, 0.5 * (hi - lo), np.inf)
            half[:, 0] = np.inf
            if relaxed:
                self._half_rel, self._lohi_rel = half, np.hstack([lo, hi])
            else:
                self._mid, self._half, self._lohi = mid, half, np.hstack([lo, hi])
        # y_0 interval end points from (q0, y1, y2): columns
        # [y1 - V, 2 y1 - y2 - A, q_min, q0 - d | y1 + V, 2 y1 - y2 + A, q_max, q0 + d].
        qmin, qmax, d, V, A = self._lt
        self._E3 = np.array([[0, 0, 0, 1, 0, 0, 0, 1], [1, 2, 0, 0, 1, 2, 0, 0], [0, -1, 0, 0, 0, -1, 0, 0]], float)
        self._off = np.column_stack([-V, -A, qmin, -d, V, A, qmax, d])
        self._sgn8 = np.array([1.0] * 4 + [-1.0] * 4)
        E3p = np.zeros((pr.num_params, 8))
        E3p[:3] = self._E3
        self._W = np.ascontiguousarray(np.hstack([pr.K.T, (pr.C @ pr.K + pr.Cp).T, E3p]))
        # Warm-start shift: row b*N + j -> b*N + j - 1 (j >= 1); rows landing on
        # j = 0 of a merged block go to range row 0; j = 0 drops out.
        shift = [-1] * m4
        for b in range(4):
            for j in range(1, N):
                shift[b * N + j] = b * N + j - 1 if (b == RANGE or j > 1) else 0
        self._shift = shift
        cap = N + 2
        self._B = np.zeros((cap, cap))
        self._SAs = np.zeros((m4, cap))
        self._tmp = np.empty(m4)
        self._cache = {}
        self._warm = [((), ()) for _ in range(n)]
        self.last_iterations = np.zeros(n, int)
        if kernel not in ("auto", "c", "numpy"):
            raise ValueError(f"DenseActiveSetBackend: kernel must be 'auto', 'c' or 'numpy', got {kernel!r}")
        self._c = None
        if kernel != "numpy":
            lib = c_kernel.load()
            if lib is None and kernel == "c":
                raise RuntimeError("DenseActiveSetBackend: the C kernel could not be built (no C compiler?)")
            if lib is not None:
                self._c = c_kernel.CKernel(lib, self)
        self.kernel = "c" if self._c is not None else "numpy"

    def reset(self) -> None:
        """Forget the warm start (e.g. at the start of an episode)."""
        self._warm = [((), ()) for _ in range(self.num_joints)]
        if self._c is not None:
            self._c.reset()

    def y0_bounds(self, P, relax=None):
        """The merged interval for ``y_0`` per joint: range, velocity,
        acceleration and (unless relaxed) deviation. Returns ``(l0, h0)``."""
        E = P[:, :3].dot(self._E3) + self._off
        if relax is not None and np.any(relax):
            rel = np.asarray(relax, bool)
            E[rel, 3] = -np.inf
            E[rel, 7] = np.inf
        return E[:, :4].max(axis=1), E[:, 4:].min(axis=1)

    # ----------------------------------------------------------------- solve
    def solve(self, P, relax=None, which=None, y0_bounds=None):
        """Solve the joints ``which`` (default all) of parameter matrix ``P``.

        Returns ``(Y (n, N), status (n,), iterations (n,))``; rows not in
        ``which`` are zero with status OK. For a joint with status OK,
        ``Y[j, 0]`` lies in the merged ``y_0`` interval exactly (it is clipped
        there; the optimum is within ``tol`` of it). ``y0_bounds`` is accepted
        for interface compatibility and not needed."""
        if self._c is not None:
            Y, status, iters, self.last_all_ok, self.last_total_iterations = self._c.solve(P, relax, which)
            self.last_iterations = iters
            return Y, status, iters
        n = P.shape[0]
        N, m4, tol = self._N, self._m4, self.tol
        # One product: the unconstrained optimum y*, its constraint values c*
        # and the eight end points of the y_0 intervals.
        Z = P.dot(self._W)
        Y = Z[:, :N]
        c = Z[:, N:N + m4]
        E = Z[:, N + m4:]
        E += self._off
        relaxed = relax is not None and bool(np.any(relax))
        if relaxed:
            rel = np.asarray(relax, bool)
            E[rel, 3] = -np.inf  # no deviation end points
            E[rel, 7] = np.inf
        t = np.abs(c - self._mid)
        if relaxed:
            t -= np.where(rel[:, None], self._half_rel, self._half)
        else:
            t -= self._half
        F = E - Y[:, :1]
        F *= self._sgn8  # > 0 where y*_0 is outside one of the y_0 intervals
        v0 = F.max(axis=1)
        viol = np.maximum(t.max(axis=1), v0).tolist()
        if which is None and max(viol) <= tol:
            # Every unconstrained optimum is feasible, hence optimal.
            for j in range(n):
                self._warm[j] = ((), ())
            if max(v0.tolist()) > 0.0:
                Y[:, 0] = np.minimum(np.maximum(Y[:, 0], E[:, :4].max(axis=1)), E[:, 4:].min(axis=1))
            self.last_iterations = iters = np.zeros(n, int)
            self.last_all_ok, self.last_total_iterations = True, 0
            return Y, iters, iters
        Y = Y.copy()
        status = [OK] * n
        iters = [0] * n
        warm = self._warm
        HCT = self._HCT
        l0 = E[:, :4].max(axis=1)
        h0 = E[:, 4:].min(axis=1)
        for j in range(n):
            if which is not None and not which[j]:
                continue
            if viol[j] <= tol:
                warm[j] = ((), ())  # the unconstrained optimum is feasible, hence optimal
                Y[j, 0] = min(max(Y[j, 0], l0[j]), h0[j])
                continue
            if l0[j] > h0[j] + tol:
                status[j] = INFEASIBLE
                warm[j] = ((), ())
                continue
            mid, half, lohi = self._joint_bounds(j, relaxed and rel[j], l0[j], h0[j])
            rows, sig = self._warm_rows(warm[j], half)
            st, rows, sig, u, it = self._gi(c[j].copy(), mid, half, lohi, rows, sig)
            status[j] = st
            iters[j] = it
            if st == OK:
                if rows:
                    Y[j] += (np.array(sig) * np.array(u)).dot(HCT[np.array(rows)])
                Y[j, 0] = min(max(Y[j, 0], l0[j]), h0[j])
                warm[j] = (tuple(rows), tuple(sig))
            else:
                warm[j] = ((), ())
        if which is not None:
            Y[~np.asarray(which, bool)] = 0.0
        self.last_iterations = iters = np.array(iters)
        self.last_all_ok, self.last_total_iterations = all(x == OK for x in status), int(iters.sum())
        return Y, np.array(status), iters

    def _joint_bounds(self, j, relaxed, l0, h0):
        """Joint ``j``'s constraint bounds ``(mid, half, lohi)``, with range
        row 0 holding the merged ``y_0`` interval ``[l0, h0]``."""
        m4 = self._m4
        mid = self._mid[j].copy()
        half = (self._half_rel if relaxed else self._half)[j].copy()
        lohi = (self._lohi_rel if relaxed else self._lohi)[j].copy()
        mid[0] = 0.5 * (l0 + h0)
        half[0] = 0.5 * (h0 - l0)
        lohi[0] = l0
        lohi[m4] = h0
        return mid, half, lohi

    def _warm_rows(self, warm, half):
        """The warm start: last tick's active set ``warm`` (rows, signs),
        shifted by one step, without rows that are gone or unbounded."""
        rows, sig = [], []
        if warm[0]:
            shift = self._shift
            seen = set()
            for r, sg in zip(*warm):
                nr = shift[r]
                if nr >= 0 and nr not in seen and half[nr] != math.inf:
                    seen.add(nr)
                    rows.append(nr)
                    sig.append(sg)
        return rows, sig

    # --------------------------------------------------------- one joint's GI
    def _entry(self, rows, sig):
        """Cached data of working set (rows, sig), or None if it is (numerically) dependent."""
        key = (tuple(rows), tuple(sig))
        e = self._cache.get(key, False)
        if e is not False:
            return e
        ra = np.array(rows)
        sa = np.array(sig)
        SAs = np.ascontiguousarray(self.S[ra].T * sa)  # (4N, m): column i = sig_i S[:, rows_i]
        M = SAs[ra] * sa[:, None]
        e = None
        try:
            L = np.linalg.cholesky(M)
            if np.min(np.diag(L)) ** 2 >= 1e-10 * np.max(self._diagS[ra]):
                e = (ra, ra + self._m4 * (sa < 0), sa, np.linalg.inv(M), SAs)
        except np.linalg.LinAlgError:
            pass
        if len(self._cache) >= self.cache_size:
            self._cache.clear()
        self._cache[key] = e
        return e

    # A solver kernel, kept whole (longer than the 80 lines a function gets
    # elsewhere): one loop over the active set whose steps share a dozen
    # local buffers, mirrored line by line in gi_kernel.c; split, it would
    # pay a call and the locals' set-up per iteration, and the two versions
    # could no longer be compared step by step.
    def _gi(self, c, mid, half, lohi, rows, sig):
        """GI on one joint. ``c`` (its constraint values at the unconstrained
        optimum) is updated in place. Returns (status, rows, sig, u, iterations)."""
        S, B, SAs, tmp = self.S, self._B, self._SAs, self._tmp
        tol, m4 = self.tol, self._m4
        u = []
        m = 0
        # Warm start: the EQP on the shifted set, made dual feasible.
        while rows:
            e = self._entry(rows, sig)
            if e is None:
                rows, sig = [], []
                break
            ra, idx8, sa, Minv, SAe = e
            ua = Minv.dot(sa * (lohi[idx8] - c[ra]))
            k = int(ua.argmin())
            if ua[k] < -1e-12:
                del rows[k], sig[k]
                continue
            np.maximum(ua, 0.0, out=ua)
            c += SAe.dot(ua)
            m = len(rows)
            B[:m, :m] = Minv
            SAs[:, :m] = SAe
            u = ua.tolist()
            break
        diag = self._diagS
        nmax = self._N
        it = 0
        refined = 0
        inf = math.inf
        c_start = None
        while True:
            np.subtract(c, mid, out=tmp)
            np.abs(tmp, out=tmp)
            tmp -= half
            if m:
                tmp[rows] = -inf  # active rows sit on their bounds (up to round-off drift)
            p = int(tmp.argmax())
            if tmp[p] <= tol:
                if it == 0 or refined >= 2:
                    return OK, rows, sig, u, it
                # Iterative refinement: the updates accumulate round-off, so
                # recompute the constraint values from the multipliers, take
                # one Newton step on the active set, and check again.
                refined += 1
                ra = np.array(rows)
                sa = np.array(sig)
                ua = np.array(u)
                Sr = S[ra]
                c_act = (c_start + (sa * ua).dot(Sr))[ra]
                ua += B[:m, :m].dot(sa * (lohi[ra + m4 * (sa < 0)] - c_act))
                np.maximum(ua, 0.0, out=ua)
                u = ua.tolist()
                c[:] = c_start + (sa * ua).dot(Sr)
                continue
            if c_start is None:
                c_start = c - (np.array(sig) * np.array(u)).dot(S[rows]) if m else c.copy()
            it += 1
            if it > self.max_iterations:
                return FAILED, rows, sig, u, it
            if c[p] < mid[p]:
                sp, bp = 1.0, lohi[p]
            else:
                sp, bp = -1.0, lohi[m4 + p]
            up = 0.0
            Sp = S[p]
            while True:
                t1, k = inf, -1
                if m:
                    rt = B[:m, :m].dot(SAs[p, :m])  # r = sp * rt
                    Czt = Sp - SAs[:, :m].dot(rt)   # C z = sp * Czt
                    rl = rt.tolist()
                    for i in range(m):
                        ri = sp * rl[i]
                        if ri > 1e-12:
                            q = u[i] / ri
                            if q < t1:
                                t1, k = q, i
                else:
                    Czt = Sp
                gamma = Czt[p]
                # z = 0 (a pure dual step) when the new normal is a combination
                # of the active ones: always once N of them are active.
                t2 = sp * (bp - c[p]) / gamma if (m < nmax and gamma > 1e-10 * diag[p]) else inf
                if t2 == inf and t1 == inf:
                    return INFEASIBLE, rows, sig, u, it
                if t2 <= t1:
                    if m + 1 >= B.shape[0]:  # more active normals than dimensions: numerically dependent
                        return FAILED, rows, sig, u, it
                    c += (t2 * sp) * Czt
                    c[p] = bp
                    if m:
                        ts = t2 * sp
                        for i in range(m):
                            u[i] -= ts * rl[i]
                        g = 1.0 / gamma
                        B[:m, :m] += np.multiply.outer(rt, rt * g)
                        col = rt * (-sp * g)
                        B[:m, m] = col
                        B[m, :m] = col
                    B[m, m] = 1.0 / gamma
                    np.multiply(Sp, sp, out=SAs[:, m])
                    rows.append(p)
                    sig.append(sp)
                    u.append(up + t2)
                    m += 1
                    break
                # Partial step, then drop the blocking constraint k.
                if t2 != inf:
                    c += (t1 * sp) * Czt
                ts = t1 * sp
                for i in range(m):
                    u[i] = max(u[i] - ts * rl[i], 0.0)
                up += t1
                last = m - 1
                if k != last:
                    sw = [k, last]
                    ws = [last, k]
                    B[sw, :m] = B[ws, :m]
                    B[:m, sw] = B[:m, ws]
                    SAs[:, sw] = SAs[:, ws]
                    rows[k], rows[last] = rows[last], rows[k]
                    sig[k], sig[last] = sig[last], sig[k]
                    u[k], u[last] = u[last], u[k]
                if last:
                    B[:last, :last] -= np.multiply.outer(B[:last, last], B[last, :last] / B[last, last])
                rows.pop()
                sig.pop()
                u.pop()
                m = last
                it += 1
                if it > self.max_iterations:
                    return FAILED, rows, sig, u, it
