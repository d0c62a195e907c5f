"""The motion side of the bound: the arm's limits, a path's profiles, and the
time-optimal duration of an executed path (Drake's Toppra).

- ``MotionLimits``: per-joint velocity (rad/s), acceleration (rad/s^2) and
  jerk (rad/s^3) limits. ``motion_limits(scenario)`` takes velocity and
  acceleration from the scenario's retimer (``RetimerConfig.limits()``: the
  arm's public velocity limits and ``rtvla.models.retiming.DEFAULT_A_MAX``
  unless the scenario says otherwise), so a what-if on the limits is a
  scenario override. The arm's model has no jerk limit; ours is the
  acceleration limit reached from zero in ``JERK_RAMP`` seconds.
- ``profiles(q, h)``: velocity, acceleration and jerk of a path sampled every
  ``h`` seconds (Savitzky-Golay derivatives: plain finite differences of a
  4 ms log turn each tick's rounding into a spike of jerk).
- ``toppra_duration(t, q, limits)``: the shortest time in which the path
  ``q(t)`` can be run under the velocity and acceleration limits, entering
  and leaving at the speeds it had (where the limits allow them). It runs
  ``rtvla.models.retiming.ToppraTimeOptimal`` (Drake's ``Toppra`` on the cubic
  spline through the waypoints) on the path resampled at equal steps of
  limit-normalised arc length (a pause is no path, so it costs no time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from rtvla.models.retiming import RetimingLimits, ToppraTimeOptimal

# Our choice (the arm's model has none): the acceleration limit may be reached from rest in 50 ms.
JERK_RAMP = 0.05
# Savitzky-Golay window (samples, odd) and order for the profiles: 11 samples
# = 44 ms at the 4 ms servo period, shorter than any move of the tasks.
_WINDOW, _ORDER = 11, 3
# Resampled points per radian of limit-normalised arc length (and at most this many per path).
_POINTS_PER_UNIT, _MAX_POINTS = 400, 400


@dataclass(frozen=True, eq=False)
class MotionLimits:
    """(n,) limits per joint: ``velocity`` rad/s, ``acceleration`` rad/s^2, ``jerk`` rad/s^3."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self):
        for name in ("velocity", "acceleration", "jerk"):
            a = np.atleast_1d(np.asarray(getattr(self, name), float))
            if a.ndim != 1 or not np.all(np.isfinite(a) & (a > 0)):
                raise ValueError(f"MotionLimits.{name} must be finite numbers > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, a)

    def scaled(self, factor: float) -> "MotionLimits":
        """Every limit times ``factor``."""
        return MotionLimits(self.velocity * factor, self.acceleration * factor, self.jerk * factor)


def motion_limits(scenario, num_joints: int = 6) -> MotionLimits:
    """The scenario's velocity and acceleration limits (its retimer's), and our jerk limit."""
    lim = scenario.retimer.limits()
    a = lim.a_max_for(num_joints)
    return MotionLimits(np.array(lim.v_max_for(num_joints)), a, a / JERK_RAMP)


def profiles(q, h: float) -> dict:
    """``{"v", "a", "j"}``: (T, n) derivatives of the path ``q`` (T, n) sampled every ``h`` s."""
    q = np.asarray(q, float)
    if q.shape[0] < _WINDOW:
        v = np.gradient(q, h, axis=0) if q.shape[0] > 1 else np.zeros_like(q)
        a = np.gradient(v, h, axis=0) if q.shape[0] > 1 else np.zeros_like(q)
        return {"v": v, "a": a, "j": np.gradient(a, h, axis=0) if q.shape[0] > 1 else np.zeros_like(q)}
    return {k: savgol_filter(q, _WINDOW, _ORDER, deriv=d, delta=h, axis=0, mode="interp")
            for k, d in (("v", 1), ("a", 2), ("j", 3))}


def limit_ratio(prof: dict, limits: MotionLimits) -> np.ndarray:
    """(T, 3): per sample, the largest |v|/v_max, |a|/a_max, |j|/j_max over the joints."""
    return np.column_stack([np.max(np.abs(prof[k]) / lim, axis=1)
                            for k, lim in (("v", limits.velocity), ("a", limits.acceleration), ("j", limits.jerk))])


def _arc_resample(t: np.ndarray, q: np.ndarray, vel: np.ndarray):
    """Waypoints at equal steps of arc length in ``q / vel`` (inf-norm per
    step: the time the slowest joint needs at full speed) and the times the
    path passed them; None if the path does not move."""
    step = np.max(np.abs(np.diff(q, axis=0)) / vel, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    if arc[-1] < 1e-9:
        return None
    k = int(np.clip(np.ceil(arc[-1] * _POINTS_PER_UNIT), 2, _MAX_POINTS - 1)) + 1
    grid = np.linspace(0.0, arc[-1], k)
    keep = np.concatenate([[True], np.diff(arc) > 0])  # interp needs increasing abscissae
    a, tt, qq = arc[keep], t[keep], q[keep]
    return np.column_stack([np.interp(grid, a, qq[:, i]) for i in range(q.shape[1])]), np.interp(grid, a, tt)


def toppra_duration(t, q, limits: MotionLimits) -> float:
    """The time-optimal duration (s) of the path ``q`` (T, n) sampled at
    times ``t`` (T,) under ``limits.velocity`` and ``limits.acceleration``,
    with the boundary speeds it had (see the module docstring); 0 for a path
    that does not move."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    if q.ndim != 2 or q.shape[0] != t.size or t.size < 2:
        raise ValueError(f"toppra_duration: needs (T,) times and (T, n) positions with T >= 2, "
                         f"got {t.shape} and {q.shape}")
    res = _arc_resample(t, q, limits.velocity)
    if res is None:
        return 0.0
    w, tw = res
    # ToppraTimeOptimal enters and leaves at the reference speed of the first
    # and last step (clipped to what the limits allow): give it the path
    # speed the run had at its two ends, in waypoint steps per second.
    v_ends = profiles(q, float(np.median(np.diff(t))))["v"][[0, -1]]
    arc_speed = np.max(np.abs(v_ends) / limits.velocity, axis=1)
    arc_step = np.max(np.abs(w[[1, -1]] - w[[0, -2]]) / limits.velocity, axis=1)
    dt = np.maximum(np.diff(tw), 1e-6)
    dt[[0, -1]] = np.minimum(arc_step / np.maximum(arc_speed, 1e-12), 1e6)
    method = ToppraTimeOptimal(RetimingLimits(dt_min=1e-6, dt_max=max(1.0, float(dt.max())),
                                              v_max=tuple(limits.velocity), a_max=tuple(limits.acceleration)),
                               respect_dt_min=False)
    return method.retime(w, dt).duration
