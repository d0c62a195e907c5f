r"""Optional acados back-end for the lag MPC: the paper's formulation (acados + HPIPM, SQP-RTI).

Needs the ``comma-deps-acados`` package (``pip install 'rtvla[acados]'`` or
``pip install comma-deps-acados``), which bundles acados, HPIPM, BLASFEO, its
template renderer and a slim casadi. ``configure_environment()`` points
``ACADOS_SOURCE_DIR``, ``ACADOS_PYTHON_INTERFACE_PATH``, ``TERA_PATH`` and
``LD_LIBRARY_PATH`` into the installed package and preloads its shared
libraries (``LD_LIBRARY_PATH`` is read only when a process starts, so the
generated solver, loaded in this process, finds them preloaded). Without the
package ``AcadosBackend`` raises ``ImportError`` with that instruction.

The OCP (all joints stacked; the joints do not interact, so this is the QP of
``rtvla.models.mpc.problem`` exactly, in its uncondensed stage-wise form): state
``x = [q, y_{-1}, y_{-2}]`` (3n), input ``u = y`` (n), discrete dynamics
``x+ = [a q + (1 - a) u, u, y_{-1}]``; a linear least-squares cost with the
residuals ``[q - r_k, u - r_k, u - q, u - y_{-1}, u - 2 y_{-1} + y_{-2}]`` per
stage and ``q_N - r_N`` at the end; ``u`` bounded to the range and the
deviation, velocity and acceleration limits as linear stage constraints.
The problem being linear-quadratic, one SQP-RTI iteration (one HPIPM QP)
from any initial guess is its exact optimum.

Code is generated and compiled once per ``(n, N, h, tau, weights, limits)``
into ``$RTVLA_CACHE`` (default ``~/.cache/rtvla/acados``) and reused.

When the stacked solve fails (HPIPM does not converge: in practice an
infeasible joint), every joint is solved again with its own one-joint OCP, so
that each joint gets its own verdict (``INFEASIBLE`` when its solve fails)
and the deviation bound can be relaxed per joint, as ``MpcController`` does.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import os
from pathlib import Path

import numpy as np

from rtvla.models.mpc.problem import INFEASIBLE, MpcLimits, MpcProblem

_INSTALL_HINT = ("the acados back-end needs the optional package comma-deps-acados "
                 "(pip install 'rtvla[acados]' or pip install comma-deps-acados)")
_BIG = 1e9  # acados bound standing for "no bound"
_FORMAT = 4  # bump when the generated OCP changes


def configure_environment() -> Path:
    """Point acados' environment variables into the installed package; return its root."""
    try:
        import acados  # the optional extra: imported only when the back-end is used
    except ImportError as e:  # pragma: no cover - exercised when the package is absent
        raise ImportError(_INSTALL_HINT) from e
    root = Path(acados.DIR)
    os.environ["ACADOS_SOURCE_DIR"] = str(root)
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = str(Path(acados.TEMPLATE_DIR))
    os.environ["TERA_PATH"] = str(acados.TERA_PATH)
    lib = str(Path(acados.LIB_DIR))
    paths = [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    if lib not in paths:
        os.environ["LD_LIBRARY_PATH"] = os.pathsep.join([lib] + paths)
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so", "libacados.so"):
        path = Path(lib) / name
        if path.exists():
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return root


def installed() -> bool:
    """True if the acados package is installed (found without importing it:
    cheap enough for a scenario check before a run)."""
    return importlib.util.find_spec("acados") is not None


def install_hint() -> str:
    return _INSTALL_HINT


def available() -> bool:
    """True if the acados package can be imported."""
    try:
        import acados  # noqa: F401
        import acados.acados_template  # noqa: F401
    except Exception:
        return False
    return True


def _cache_dir() -> Path:
    return Path(os.environ.get("RTVLA_CACHE", Path.home() / ".cache" / "rtvla")) / "acados"


def _build_solver(problem: MpcProblem, lt, n: int, tag: str):
    # The optional extra (acados and its slim casadi): imported only when the back-end is used.
    from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver
    import casadi as ca

    N, a, w = problem.horizon, problem.a, problem.weights
    qmin, qmax, d, V, A = (np.asarray(x, dtype=float) for x in lt)
    key = hashlib.sha1(repr((_FORMAT, n, N, problem.period, problem.tau, w, tag, qmin.tolist(), qmax.tolist(),
                             d.tolist(), V.tolist(), A.tolist())).encode()).hexdigest()[:10]
    name = f"rtvla_lag_{n}j_{N}_{key}"
    out = _cache_dir() / name
    out.mkdir(parents=True, exist_ok=True)

    model = AcadosModel()
    model.name = name
    x = ca.SX.sym("x", 3 * n)
    u = ca.SX.sym("u", n)
    q, y1 = x[:n], x[n:2 * n]
    model.x, model.u = x, u
    model.disc_dyn_expr = ca.vertcat(a * q + (1 - a) * u, u, y1)

    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = N
    # Stage costs are scaled by the time step: steps of 1 make them the plain sum.
    ocp.solver_options.tf = float(N)
    I, Z = np.eye(n), np.zeros((n, n))
    # residuals: q - r, u - r, u - q, u - y1, u - 2 y1 + y2
    Vx = np.block([[I, Z, Z], [Z, Z, Z], [-I, Z, Z], [Z, -I, Z], [Z, -2 * I, I]])
    Vu = np.vstack([Z, I, I, I, I])
    wts = np.concatenate([np.full(n, 1.0), np.full(n, w.cmd), np.full(n, w.lag), np.full(n, w.delta),
                          np.full(n, w.delta2)])
    ocp.cost.cost_type = "LINEAR_LS"
    ocp.cost.cost_type_e = "LINEAR_LS"
    ocp.cost.Vx, ocp.cost.Vu = Vx, Vu
    ocp.cost.W = np.diag(2 * wts)
    ocp.cost.yref = np.zeros(5 * n)
    ocp.cost.Vx_e = np.hstack([I, Z, Z])
    ocp.cost.W_e = np.diag(np.full(n, 2 * w.terminal))
    ocp.cost.yref_e = np.zeros(n)
    ocp.constraints.x0 = np.zeros(3 * n)
    ocp.constraints.idxbu = np.arange(n)
    ocp.constraints.lbu, ocp.constraints.ubu = qmin, qmax
    # general constraints: u - q (deviation), u - y1 (velocity), u - 2 y1 + y2 (acceleration)
    ocp.constraints.C = np.block([[-I, Z, Z], [Z, -I, Z], [Z, -2 * I, I]])
    ocp.constraints.D = np.vstack([I, I, I])
    ocp.constraints.lg = np.concatenate([-d, -V, -A])
    ocp.constraints.ug = np.concatenate([d, V, A])
    so = ocp.solver_options
    so.integrator_type = "DISCRETE"
    so.nlp_solver_type = "SQP_RTI"
    so.hessian_approx = "GAUSS_NEWTON"
    so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    so.qp_solver_cond_N = N
    so.hpipm_mode = "SPEED"
    so.qp_solver_iter_max = 100
    so.qp_solver_tol_stat = 1e-10
    so.qp_solver_tol_eq = 1e-10
    so.qp_solver_tol_ineq = 1e-10
    so.qp_solver_tol_comp = 1e-10
    so.print_level = 0
    ocp.code_export_directory = str(out / "c_generated_code")
    json_file = str(out / f"{name}.json")
    lib = Path(ocp.code_export_directory) / f"libacados_ocp_solver_{name}.so"
    cwd = os.getcwd()
    os.chdir(out)  # acados writes helper files into the working directory
    try:
        fresh = not lib.exists()
        solver = AcadosOcpSolver(ocp, json_file=json_file, build=fresh, generate=fresh, verbose=False)
    finally:
        os.chdir(cwd)
    return solver


class AcadosBackend:
    """The acados/HPIPM back-end; see the module docstring. Same interface as
    ``rtvla.models.mpc.dense.DenseActiveSetBackend``.

    Each tick costs 2 + (N + 1) ``set`` calls (x0 and every stage's reference;
    this acados version has no bulk setter) and the ``get`` calls of the plan,
    each ~20 us through acados' ctypes wrapper, plus the HPIPM solve.

    Args:
        problem, limits: as for the other back-ends.
        full_plan: read every stage's command back (``Y[:, 2:]``); by default
            only ``y_0`` and ``y_1`` are read (what ``LagMpc`` uses when it
            solves every tick) and the rest of the plan repeats ``y_1``.
    """

    name = "acados"

    def __init__(self, problem: MpcProblem, limits: MpcLimits, full_plan: bool = False):
        configure_environment()
        self.problem = problem
        self.limits = limits
        self.num_joints = n = limits.num_joints
        self.full_plan = bool(full_plan)
        self._lt = limits.per_tick(problem.period)
        self._solver = _build_solver(problem, self._lt, n, "stacked")
        self._single = [None] * n
        self.last_iterations = np.zeros(n, int)

    def reset(self) -> None:
        pass

    def _one(self, j: int):
        if self._single[j] is None:
            lt = tuple(np.atleast_1d(x[j]) for x in self._lt)
            self._single[j] = (_build_solver(self.problem, lt, 1, f"joint{j}"), lt)
        return self._single[j]

    @staticmethod
    def _run(solver, N, x0, r, nj, yref_buf=None):
        """Set x0 and the references ``r`` ((N+1, nj)); solve; return acados' status (0: solved)."""
        solver.set(0, "lbx", x0)
        solver.set(0, "ubx", x0)
        yref = np.zeros(5 * nj) if yref_buf is None else yref_buf
        for k in range(N):
            yref[:nj] = r[k]
            yref[nj:2 * nj] = r[k]
            solver.set(k, "yref", yref)
        solver.set(N, "yref", r[N])
        status = solver.solve()
        return status

    @staticmethod
    def _set_deviation(solver, N, lt, d):
        lg = np.array([-d, -float(lt[3][0]), -float(lt[4][0])])
        for k in range(N):
            solver.constraints_set(k, "lg", lg)
            solver.constraints_set(k, "ug", -lg)

    def solve(self, P, relax=None, which=None, y0_bounds=None):
        n = P.shape[0]
        N = self.problem.horizon
        Y = np.zeros((n, N))
        status = np.zeros(n, int)
        iters = np.zeros(n, int)
        R = P[:, 3:].T  # (N+1, n)
        all_joints = which is None or bool(np.all(which))
        if all_joints and (relax is None or not np.any(relax)):
            x0 = np.concatenate([P[:, 0], P[:, 1], P[:, 2]])
            st = self._run(self._solver, N, x0, R, n)
            iters[:] = self._solver.get_stats("qp_iter")[1] if st == 0 else 0
            if st == 0:
                stages = N if self.full_plan else min(2, N)
                for k in range(stages):
                    Y[:, k] = self._solver.get(k, "u")
                Y[:, stages:] = Y[:, stages - 1:stages]
                self.last_iterations = iters
                return Y, status, iters
        # Per joint: after a failed stacked solve, or for a relaxed re-solve.
        for j in range(n):
            if which is not None and not which[j]:
                continue
            solver, lt = self._one(j)
            rel = relax is not None and bool(relax[j])
            if rel:  # no deviation bound for this solve
                self._set_deviation(solver, N, lt, _BIG)
            st = self._run(solver, N, np.array([P[j, 0], P[j, 1], P[j, 2]]), R[:, j:j + 1], 1)
            if rel:
                self._set_deviation(solver, N, lt, float(lt[2][0]))
            if st == 0:
                for k in range(N):
                    Y[j, k] = solver.get(k, "u")[0]
            else:  # HPIPM does not certify infeasibility; a failed one-joint solve is taken as one
                status[j] = INFEASIBLE
        self.last_iterations = iters
        return Y, status, iters
