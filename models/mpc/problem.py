"""The MPC's problem: limits, weights and the condensed per-joint QP
(``rtvla.models.mpc`` describes it)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models import arm
from rtvla.models.arguments import whole_number
from rtvla.models.servo.lag import DEFAULT_TAU, pole, prediction

RANGE, DEV, VEL, ACC = range(4)
BLOCKS = ("range", "deviation", "velocity", "acceleration")

# Per-joint solve status returned by back-ends (their common interface).
OK, INFEASIBLE, FAILED = 0, 1, 2

# Default command acceleration limit (rad/s^2), per joint. Not in the public
# spec (docs/design.md, Reference figures, lists velocity and effort only). Chosen from the effort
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
        velocity = the URDF velocity limits (docs/design.md, Reference figures); acceleration =
        ``DEFAULT_ACCELERATION``; deviation = ``tau * velocity``: the largest
        ``y - q`` at which the lag ``q' = (y - q) / tau`` stays within v_max.
        """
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
