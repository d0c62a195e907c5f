"""Bounds and weights of the retiming methods (``RetimingLimits``) and the
per-step duration bounds they give a chunk (``step_bounds``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models.retiming.errors import InfeasibleRetimingError, RetimingError

# The arm's public joint velocity limits (docs/design.md, "Reference figures").
DEFAULT_V_MAX = (3.14, 3.14, 3.14, 6.28, 6.28, 6.28)
# Not in the arm's specification (our choice; used by ``toppra`` as its limit and by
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
    The defaults are the reference configuration (docs/design.md, "Reference
    figures").

    Args:
        dt_min: shortest step (s); 8 ms.
        dt_max: longest step (s); 25 ms.
        v_max: joint speed limits (rad/s), one per joint or one for all;
            ``None`` = no velocity limit. Default: the arm's 6 joints' limits.
        a_max: joint acceleration limits (rad/s^2), one per joint or one for
            all; ``toppra``'s limit and ``accel_sqp``'s unit. ``None`` is
            allowed except for those two. Default: ``DEFAULT_A_MAX``.
        lambda_acc: weight of the acceleration term; 10.
        lambda_time: weight of the reference-speed term; 1.
        lambda_jerk: weight of ``accel_sqp``'s jerk term (not in the paper
            or the reference configuration: our addition, see ``accel_sqp``).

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


def step_bounds(d: np.ndarray, limits: RetimingLimits) -> tuple[np.ndarray, np.ndarray]:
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

