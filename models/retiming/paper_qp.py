r"""``paper_qp`` (``PaperQp``) -- the paper's quadratic program (section 4.1), as
written, over ``z`` (notation of ``rtvla.models.retiming``)::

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
with positions in rad and the default weights (``RetimingLimits``), ``lambda_acc ||D2_i||^2``
is ~1e-2 even at an abrupt move, so the durations change by under 1 %;
the paper does not say its units (``analysis/bench_retimer.py`` also runs
it as if in degrees).
"""

from __future__ import annotations

import numpy as np

from rtvla.models.retiming.base import RetimingMethod
from rtvla.models.retiming.chunk import check_chunk
from rtvla.models.retiming.limits import RetimingLimits, step_bounds
from rtvla.models.retiming.qp_backends import OsqpBackend, QpBackend
from rtvla.models.retiming.sparsity import SparsityPatterns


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
        self._patterns = SparsityPatterns()
        self._ones = {}

    def problem(self, w: np.ndarray, dt_ref: np.ndarray):
        """The QP in OSQP form for a validated chunk, over ``x = z * dt_ref``:
        ``(P_diag, q, l, u, scale, (dt_lo, dt_hi))`` with ``P = diag(P_diag)``,
        ``A = I``; the paper's objective is ``scale * (1/2 x'Px + q'x) +
        lambda_time * sum(z_ref^2)``; ``dt_lo, dt_hi`` the step bounds (s)."""
        L = self.limits
        d = np.diff(w, axis=0)
        lo_dt, hi_dt = step_bounds(d, L)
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

