r"""The lag-compensating MPC's quadratic program (paper §4.2) and its solver back-ends.

The problem
-----------
Per joint (the problem separates: nothing couples the joints), with the lag
model ``q_{k+1} = a q_k + (1 - a) y_k``, ``a = exp(-h / tau)``::

    min_{y_0..y_{N-1}}  sum_{k<N} [ (q_k - r_k)^2 + l_cmd (y_k - r_k)^2 + l_lag (y_k - q_k)^2
                                   + l_d (y_k - y_{k-1})^2 + l_dd (y_k - 2 y_{k-1} + y_{k-2})^2 ]
                        + l_f (q_N - r_N)^2
    s.t.   q_min <= y_k <= q_max                      (range)
           |y_k - q_k|                 <= d_max       (deviation)
           |y_k - y_{k-1}|             <= h v_max     (velocity)
           |y_k - 2 y_{k-1} + y_{k-2}| <= h^2 a_max   (acceleration)

``q`` is affine in ``y`` and ``q_0`` (``q = phi q_0 + G y``), so the problem
is *condensed*: a dense strictly convex QP in the ``N`` commands of one joint,
``min 1/2 y'Hy + g'y`` s.t. ``lo <= C y + Cp p <= hi``, whose data depend on
the tick only through the parameter vector (one per joint)::

    p = [q_0, y_{-1}, y_{-2}, r_0, ..., r_N]        (N + 4 values)

``H``, ``C`` and the maps ``g = Kg p``, ``Cp p`` depend only on ``(N,
weights, a)`` and are built once (``MpcProblem``); a tick costs a few small
matrix products. The range is imposed on ``y`` (as the paper writes it); since
``q_{k+1}`` is a convex combination of ``q_k`` and ``y_k``, ``q`` then stays in
range whenever ``q_0`` is. ``H`` is positive definite as long as one weight
besides the ``q - r`` term's is positive (``MpcWeights`` checks it:
``y_{N-1}`` acts on no ``q_k`` but ``q_N``), so the optimum is unique and
back-ends agree on it.

Constraint rows are four blocks of ``N`` (``RANGE, DEV, VEL, ACC``; row
``block * N + k``); the objective is exactly the paper's cost
(``MpcProblem.objective``).

Infeasibility and priority
--------------------------
The actuator limits (range, velocity, acceleration) are hard; the deviation
bound is the soft one. ``MpcController`` solves the full QP; a joint whose QP
is infeasible is solved again *without the deviation bound* (the ``l_lag``
term still penalises deviation); a joint that is still infeasible (its
previous commands cannot be brought inside the limits within the horizon) or
whose solve fails gets the *fallback*: one braking-aware, rate-limited step
towards a target (``safe_step``), which honours, in this priority order, the
range, the velocity limit, the acceleration limit and the deviation bound,
each as far as the ones before it allow. Every command, whatever path it took,
is finally projected onto that same priority set, so no command ever leaves
the range, and none violates a rate limit that could be honoured.

Back-ends
---------
One interface, ``solve(P, relax=None, which=None) -> (Y, status,
iterations)``, over ``n`` joints at once (``P`` is ``(n, N + 4)``; ``status``
per joint ``OK``, ``INFEASIBLE`` or ``FAILED``; ``relax`` drops the deviation
bound of some joints, ``which`` solves only some):

- ``DenseActiveSetBackend`` ("dense", the default): a Goldfarb-Idnani dual
  active-set method in range-space form on the condensed problem, exact (it
  stops at a KKT point to 1e-9, with iterative refinement), warm-started from
  the previous tick's active set shifted by one step. ``H^-1 C'`` and
  ``S = C H^-1 C'`` are precomputed, so an iteration is a handful of
  length-4N vector operations; one product gives every joint's unconstrained
  optimum and its feasibility check, and only joints with a violated
  constraint enter the active-set loop. The loop runs in C
  (``rtvla.models.gi_kernel``, compiled on first use) or, without a C
  compiler, in numpy (``kernel="numpy"``): the same algorithm.
- ``OsqpBackend`` ("osqp"): OSQP, one problem per joint, built once,
  updated (``q``, ``l``, ``u``) and warm-started every tick, with polishing.
- ``AcadosBackend`` ("acados", optional, ``rtvla.models.mpc_acados``): the
  paper's acados/HPIPM OCP formulation, all joints in one OCP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models.arguments import whole_number
from rtvla.models.servo.lag import DEFAULT_TAU, pole, prediction

RANGE, DEV, VEL, ACC = range(4)
BLOCKS = ("range", "deviation", "velocity", "acceleration")

# Per-joint solve status returned by back-ends.
OK, INFEASIBLE, FAILED = 0, 1, 2

# Per-joint command codes of MpcController (and LagMpc's status).
CODE_OPTIMAL = 0          # the full QP's optimum
CODE_RELAXED = 1          # the QP's optimum without the deviation bound (the full QP was infeasible)
CODE_FALLBACK_INFEASIBLE = 2  # fallback: even the hard limits are infeasible over the horizon
CODE_FALLBACK_FAILED = 3  # fallback: the solver failed, hit its iteration cap or its time budget
CODE_HOLD = 4             # invalid input (non-finite reference or reading): braking hold (LagMpc)
CODE_PLAN = 5             # a tick between solves (solve_every > 1): the previous plan's next command

# Default command acceleration limit (rad/s^2), per joint. Not in the public
# spec (DESIGN §5 lists velocity and effort only). Chosen from the effort
# limits over the nominal reflected inertia at HOME_Q (ArmPlant): joint 2,
# the weakest big joint, can accelerate at 18 N m / 0.228 kg m^2 = 79 rad/s^2
# unloaded (joints 1 and 3: 116 and 255), so 80 rad/s^2 for joints 1-3; the
# wrist joints (3 N m on 0.003-0.005 kg m^2: 650-1100 rad/s^2) get 200 rad/s^2.
# It bounds the *command's* second difference; the realised joint
# acceleration, filtered by the servo lag, stays far lower (about 27 rad/s^2
# at peak in a 3x ArmPlant episode, analysis/bench_mpc.py). With 40 rad/s^2
# the tracking is hardly better or worse but the constraint is active at half
# of the ticks of a 3x episode.
DEFAULT_ACCELERATION = (80.0, 80.0, 80.0, 200.0, 200.0, 200.0)


@dataclass(frozen=True)
class MpcWeights:
    """Objective weights (the ``q - r`` term has weight 1).

    Args:
        cmd: lambda_cmd on ``y - r``: keeps the command near the reference.
        lag: lambda_lag on ``y - q``: penalises pre-amplification.
        delta: lambda_Delta on the command's first difference.
        delta2: lambda_Delta2 on its second difference.
        terminal: lambda_f on ``q_N - r_N``.

    The defaults were chosen on 3x ArmPlant episodes (N = 15; RMS tracking
    error over the baseline's, and the command's RMS second difference in
    rad/s^2): the defaults give 0.09 and 19. ``y - r`` and ``y - q`` are both
    about ``tau v`` whenever the lag is compensated on a ramp, so their weights
    must stay small: ``cmd`` = 0.2 gives 0.38, ``lag`` = 0.05 gives 0.17.
    ``delta2`` trades tracking for smoothness (2: 0.07 and 24; 200: 0.11 and
    18); a larger ``terminal`` makes up for the horizon (N h = 60 ms) being
    shorter than tau (1: 0.12; 50: 0.07). ``delta`` = 1 (vs 0) costs nothing in
    tracking and trims the command's jerk by 8 %.
    """

    cmd: float = 0.02
    lag: float = 0.0
    delta: float = 1.0
    delta2: float = 20.0
    terminal: float = 10.0

    def __post_init__(self):
        for name in ("cmd", "lag", "delta", "delta2", "terminal"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"MpcWeights.{name} must be a finite number >= 0, got {v!r}")
        if self.cmd + self.lag + self.delta + self.delta2 + self.terminal <= 0:
            # y_{N-1} acts on no other term: the QP would not have a unique optimum.
            raise ValueError("MpcWeights: at least one of cmd, lag, delta, delta2, terminal must be > 0")


def _joint_array(value, n: int, name: str, positive: bool) -> np.ndarray:
    a = np.array(value, dtype=float, copy=True).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,) or not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        raise ValueError(f"MpcLimits.{name} must be {n} finite values{' > 0' if positive else ''}, got {value!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class MpcLimits:
    """Per-joint limits of the command, physical units (arrays of shape (n,)).

    Args:
        lower, upper: position range of the command (rad), lower < upper.
        velocity: v_max (rad/s): ``|y_k - y_{k-1}| <= h v_max``.
        acceleration: a_max (rad/s^2): ``|y_k - 2 y_{k-1} + y_{k-2}| <= h^2 a_max``.
        deviation: d_max (rad): ``|y_k - q_k| <= d_max``.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    deviation: np.ndarray

    def __post_init__(self):
        n = np.asarray(self.lower).reshape(-1).size
        for name in ("lower", "upper", "velocity", "acceleration", "deviation"):
            object.__setattr__(self, name, _joint_array(getattr(self, name), n, name,
                                                        positive=name not in ("lower", "upper")))
        if np.any(self.lower >= self.upper):
            raise ValueError(f"MpcLimits: lower must be < upper, got {self.lower} and {self.upper}")

    @property
    def num_joints(self) -> int:
        return int(self.lower.size)

    @classmethod
    def for_arm(cls, tau: float = DEFAULT_TAU, velocity=None, acceleration=None, deviation=None,
                margin: float = 0.0) -> "MpcLimits":
        """The rtvla arm's limits (``rtvla.models.arm.joint_limits``).

        Defaults: range = the URDF position limits shrunk by ``margin`` (rad);
        velocity = the URDF velocity limits (DESIGN §5); acceleration =
        ``DEFAULT_ACCELERATION``; deviation = ``tau * velocity``: the largest
        ``y - q`` at which the lag ``q' = (y - q) / tau`` stays within v_max.
        """
        from rtvla.models import arm

        lim = arm.joint_limits()
        v = lim.velocity if velocity is None else velocity
        v = _joint_array(v, arm.NUM_JOINTS, "velocity", True)
        return cls(lower=lim.lower + margin, upper=lim.upper - margin, velocity=v,
                   acceleration=DEFAULT_ACCELERATION if acceleration is None else acceleration,
                   deviation=tau * v if deviation is None else deviation)

    def per_tick(self, period: float) -> tuple[np.ndarray, ...]:
        """(q_min, q_max, d_max, h v_max, h^2 a_max), each (n,)."""
        return (self.lower, self.upper, self.deviation, period * self.velocity,
                period * period * self.acceleration)


class MpcProblem:
    """The condensed per-joint QP for one ``(N, h, tau, weights)``; see the module docstring.

    Attributes (numpy arrays; ``m = 4 N`` constraint rows, ``P = N + 4`` parameters):
        horizon (N), period (h), tau, a, weights.
        H (N, N), Kg (N, P): objective ``1/2 y'Hy + (Kg p)'y + const``.
        C (m, N), Cp (m, P): constraint values ``C y + Cp p``.
        K (N, P): the unconstrained optimum ``y* = K p``.
        phi (N+1,), G (N+1, N): the prediction ``q = phi q_0 + G y``.
    """

    def __init__(self, horizon: int, period: float, tau: float, weights: MpcWeights = MpcWeights()):
        whole_number(horizon, "MpcProblem: horizon N", 1)
        for name, v in (("period", period), ("tau", tau)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MpcProblem: {name} must be a finite number > 0 s, got {v!r}")
        self.horizon = N = int(horizon)
        self.period = float(period)
        self.tau = float(tau)
        self.weights = weights
        self.a = a = pole(period, tau)
        P = self.num_params = N + 4
        eye = np.eye(N)
        # Each signal as a map (y-part, p-part).
        Yy, Yp = eye, np.zeros((N, P))
        phi, G = prediction(N, a)
        Qy, Qp = G, np.zeros((N + 1, P))
        Qp[:, 0] = phi
        Rp = np.zeros((N + 1, P))
        Rp[:, 3:] = np.eye(N + 1)
        D1y = eye - np.eye(N, k=-1)
        D1p = np.zeros((N, P))
        D1p[0, 1] = -1.0
        D2y = eye - 2 * np.eye(N, k=-1) + np.eye(N, k=-2)
        D2p = np.zeros((N, P))
        D2p[0, 1], D2p[0, 2] = -2.0, 1.0
        if N > 1:
            D2p[1, 1] = 1.0
        w = weights
        self._residuals = [
            (Qy, Qp - Rp, np.r_[np.ones(N), w.terminal]),
            (Yy, Yp - Rp[:N], np.full(N, w.cmd)),
            (Yy - Qy[:N], Yp - Qp[:N], np.full(N, w.lag)),
            (D1y, D1p, np.full(N, w.delta)),
            (D2y, D2p, np.full(N, w.delta2)),
        ]
        self.H = 2 * sum(Ey.T @ (wt[:, None] * Ey) for Ey, Ep, wt in self._residuals)
        self.Kg = 2 * sum(Ey.T @ (wt[:, None] * Ep) for Ey, Ep, wt in self._residuals)
        self.H = 0.5 * (self.H + self.H.T)
        self.C = np.vstack([Yy, Yy - Qy[:N], D1y, D2y])
        self.Cp = np.vstack([Yp, Yp - Qp[:N], D1p, D2p])
        self.phi, self.G = phi, G
        self.Hinv = np.linalg.inv(self.H)
        self.Hinv = 0.5 * (self.Hinv + self.Hinv.T)
        self.K = -self.Hinv @ self.Kg
        self.num_constraints = 4 * N

    # ------------------------------------------------------------ parameters
    def params(self, q0, y_prev1, y_prev2, reference) -> np.ndarray:
        """The parameter matrix ``(n, N + 4)``: rows ``[q0, y_{-1}, y_{-2}, r_0..r_N]``.

        ``reference`` is ``(N + 1, n)``: the targets for ``q_0 .. q_N`` (and for
        ``y_0 .. y_{N-1}``)."""
        r = np.asarray(reference, dtype=float)
        return np.column_stack([np.asarray(q0, float), np.asarray(y_prev1, float),
                                np.asarray(y_prev2, float), r.T])

    def bounds(self, limits_tick, relax=None) -> tuple[np.ndarray, np.ndarray]:
        """Constant bounds ``(lo, hi)``, each ``(n, 4N)``, on ``C y + Cp p``;
        a joint with ``relax`` true has no deviation bound."""
        qmin, qmax, d, V, A = limits_tick
        N = self.horizon
        n = qmin.size
        lo = np.empty((n, 4 * N))
        hi = np.empty((n, 4 * N))
        for b, (l, u) in enumerate(((qmin, qmax), (-d, d), (-V, V), (-A, A))):
            lo[:, b * N:(b + 1) * N] = l[:, None]
            hi[:, b * N:(b + 1) * N] = u[:, None]
        if relax is not None and np.any(relax):
            lo[np.asarray(relax), N:2 * N] = -np.inf
            hi[np.asarray(relax), N:2 * N] = np.inf
        return lo, hi

    # --------------------------------------------------------------- checks
    def predict(self, y, q0) -> np.ndarray:
        """``q_0 .. q_N`` ((N+1,) or (n, N+1)) for commands ``y`` and start ``q0``."""
        y = np.asarray(y, dtype=float)
        return np.asarray(q0, dtype=float)[..., None] * self.phi + y @ self.G.T

    def objective(self, y, p) -> np.ndarray:
        """The paper's cost, evaluated directly from its terms, per joint."""
        y = np.atleast_2d(np.asarray(y, dtype=float))
        p = np.atleast_2d(np.asarray(p, dtype=float))
        N = self.horizon
        w = self.weights
        q = self.predict(y, p[:, 0])
        r = p[:, 3:]
        ext = np.column_stack([p[:, 2], p[:, 1], y])  # y_{-2}, y_{-1}, y_0..y_{N-1}
        d1 = ext[:, 2:] - ext[:, 1:-1]
        d2 = ext[:, 2:] - 2 * ext[:, 1:-1] + ext[:, :-2]
        return (np.sum((q[:, :N] - r[:, :N]) ** 2, axis=1) + w.cmd * np.sum((y - r[:, :N]) ** 2, axis=1)
                + w.lag * np.sum((y - q[:, :N]) ** 2, axis=1) + w.delta * np.sum(d1 ** 2, axis=1)
                + w.delta2 * np.sum(d2 ** 2, axis=1) + w.terminal * (q[:, N] - r[:, N]) ** 2)

    def violation(self, y, p, limits_tick, relax=None) -> np.ndarray:
        """Largest constraint violation per joint (0 if feasible), and per block:
        returns ``(n, 4)``, columns ``BLOCKS``."""
        y = np.atleast_2d(np.asarray(y, dtype=float))
        p = np.atleast_2d(np.asarray(p, dtype=float))
        c = y @ self.C.T + p @ self.Cp.T
        lo, hi = self.bounds(limits_tick, relax)
        v = np.maximum(np.maximum(lo - c, c - hi), 0.0)
        N = self.horizon
        return v.reshape(v.shape[0], 4, N).max(axis=2)

    def joint_qp(self, p, limits_tick_j, relax: bool = False):
        """One joint's QP as ``(H, g, C, l, u)``: ``min 1/2 y'Hy + g'y`` s.t.
        ``l <= C y <= u`` -- for external solvers. ``limits_tick_j``: the five
        per-tick limits of that joint (scalars)."""
        p = np.asarray(p, dtype=float)
        lt = tuple(np.atleast_1d(np.asarray(x, dtype=float)) for x in limits_tick_j)
        lo, hi = self.bounds(lt, np.array([relax]))
        cp = self.Cp @ p
        return self.H, self.Kg @ p, self.C, lo[0] - cp, hi[0] - cp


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


def safe_step(target, y1, y2, limits_tick, q0=None) -> np.ndarray:
    """The fallback command: one rate-limited step from ``y_{-1}`` towards ``target``.

    The step is the velocity from which the command can still brake to rest at
    ``target`` with the acceleration limit (``v <= -A/2 + sqrt(A^2/4 + 2 A |e|)``
    per tick, ``e`` the distance to go), capped at the velocity limit, then
    projected onto ``priority_interval`` -- so it honours the range always and
    the velocity, acceleration and deviation limits whenever they can be
    honoured, in that order. ``target`` is clipped into the range first, so
    the fallback never steers at a limit."""
    qmin, qmax, d, V, A = limits_tick
    goal = np.clip(target, qmin, qmax)
    e = goal - y1
    vmag = np.minimum(-0.5 * A + np.sqrt(0.25 * A * A + 2.0 * A * np.abs(e)), V)
    y = y1 + np.sign(e) * np.minimum(vmag, np.abs(e))
    lo, hi = priority_interval(y1, y2, limits_tick, q0)
    return np.clip(y, lo, hi)


# ===================================================================== back-ends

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
        self._lib = self._handle = None
        if kernel != "numpy":
            from rtvla.models import gi_kernel

            lib = gi_kernel.load()
            if lib is None and kernel == "c":
                raise RuntimeError("DenseActiveSetBackend: the C kernel could not be built (no C compiler?)")
            if lib is not None:
                self._init_kernel(lib)
        self.kernel = "c" if self._lib is not None else "numpy"

    def _init_kernel(self, lib) -> None:
        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
        n, N = self.num_joints, self._N
        keep = dict(W=f64(self._W), off=f64(self._off), sgn8=f64(self._sgn8), mid=f64(self._mid),
                    half=f64(self._half), half_rel=f64(self._half_rel), lohi=f64(self._lohi),
                    lohi_rel=f64(self._lohi_rel), S=f64(self.S), HCT=f64(self._HCT), diagS=f64(self._diagS),
                    shift=np.ascontiguousarray(self._shift, dtype=np.int32),
                    dims=np.array([n, N, self._B.shape[0], self.max_iterations], dtype=np.int32))
        addr = {k: v.ctypes.data for k, v in keep.items()}
        self._handle = lib.rtvla_create(addr["dims"], self.tol, *(addr[k] for k in (
            "W", "off", "sgn8", "mid", "half", "half_rel", "lohi", "lohi_rel", "S", "HCT", "diagS", "shift")))
        self._keep = keep  # the kernel points into these arrays
        self._lib = lib
        self._PinT = np.zeros((self.problem.num_params, n))
        self._Yout = np.zeros((n, N))
        self._st = np.zeros(n, np.int32)
        self._it = np.zeros(n, np.int32)
        self._rel = np.zeros(n, np.uint8)
        self._whi = np.zeros(n, np.uint8)
        self._addr = [self._PinT.ctypes.data, self._rel.ctypes.data, self._whi.ctypes.data,
                      self._Yout.ctypes.data, self._st.ctypes.data, self._it.ctypes.data]
        self._ok = np.zeros(n, int)
        self._ok.setflags(write=False)

    def __del__(self):
        if getattr(self, "_handle", None) is not None:
            self._lib.rtvla_destroy(self._handle)
            self._handle = None

    def reset(self) -> None:
        """Forget the warm start (e.g. at the start of an episode)."""
        self._warm = [((), ()) for _ in range(self.num_joints)]
        if self._handle is not None:
            self._lib.rtvla_reset(self._handle)

    def _solve_c(self, P, relax, which):
        a = self._addr
        np.copyto(self._PinT, P.T)  # a plain copy when P is the transpose of a C array (LagMpc's)
        rel = 0
        whi = 0
        if relax is not None and np.any(relax):
            self._rel[:] = relax
            rel = a[1]
        if which is not None:
            self._whi[:] = which
            whi = a[2]
        code = self._lib.rtvla_solve(self._handle, a[0], rel, whi, a[3], a[4], a[5])
        worst = code & 15
        self.last_total_iterations = code >> 4
        self.last_all_ok = worst == OK
        iters = self._it.astype(int)
        self.last_iterations = iters
        return self._Yout.copy(), (self._ok if worst == OK else self._st.astype(int)), iters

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
        if self._handle is not None:
            return self._solve_c(P, relax, which)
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
        shift = self._shift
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
            rj = relaxed and rel[j]
            mid = self._mid[j].copy()
            half = (self._half_rel if rj else self._half)[j].copy()
            lohi = (self._lohi_rel if rj else self._lohi)[j].copy()
            mid[0] = 0.5 * (l0[j] + h0[j])
            half[0] = 0.5 * (h0[j] - l0[j])
            lohi[0] = l0[j]
            lohi[m4] = h0[j]
            rows, sig = [], []
            if warm[j][0]:
                seen = set()
                for r, sg in zip(*warm[j]):
                    nr = shift[r]
                    if nr >= 0 and nr not in seen and half[nr] != math.inf:
                        seen.add(nr)
                        rows.append(nr)
                        sig.append(sg)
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
        import osqp
        from scipy import sparse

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
        for j in range(n):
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
        self.last_iterations = iters
        return Y, status, iters


BACKENDS = ("dense", "osqp", "acados")


def make_backend(name: str, problem: MpcProblem, limits: MpcLimits, **options):
    """A back-end by name: ``dense``, ``osqp`` or ``acados`` (optional; raises
    ``ImportError`` with instructions when the package is missing)."""
    if name == "dense":
        return DenseActiveSetBackend(problem, limits, **options)
    if name == "osqp":
        return OsqpBackend(problem, limits, **options)
    if name == "acados":
        from rtvla.models.mpc_acados import AcadosBackend

        return AcadosBackend(problem, limits, **options)
    raise ValueError(f"unknown MPC back-end {name!r}; choose one of {BACKENDS}")


# ===================================================================== controller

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

    def solve(self, P, fallback_target=None) -> MpcResult:
        """Commands for parameter matrix ``P`` (n, N+4); ``fallback_target``
        (n,) is where a fallback joint steers (default ``r_0``)."""
        if self.time_budget is not None:
            import time
            t0 = time.perf_counter()
        be = self.backend
        exact = getattr(be, "y0_in_interval", False)
        if not exact:
            l0, h0, lh, hh = self.step_bounds(P)
        Y, status, iters = be.solve(P)
        over = self.time_budget is not None and time.perf_counter() - t0 > self.time_budget
        if over:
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
