"""Fit a first-order-plus-dead-time model to a step response.

Model, for a step of the target from ``y0`` to ``y1`` at ``t0``::

    y(t) = y0                                                for t < t0 + d
    y(t) = y1 + (y0 - y1) exp(-(t - t0 - d) / tau)           for t >= t0 + d

:func:`fit_first_order` finds ``tau`` (time constant, s) and ``d`` (dead time,
s) by least squares on the samples at ``t >= t0``: a log-linear fit of
``log((y1 - y) / (y1 - y0))`` over the 10-90 % part of the rise gives the start,
``scipy.optimize.least_squares`` (trust-region, bounds ``tau > 0``,
``0 <= d <= t[-1] - t0``, analytic Jacobian) refines it, from that start and
from a zero-dead-time start; the better of the two is kept.

Works for rising and falling steps; ``y`` and ``y0``/``y1`` are in any one unit
(the residual is in that unit), times in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

MIN_SAMPLES_AFTER_STEP = 5


@dataclass(frozen=True)
class FirstOrderFit:
    """Result of :func:`fit_first_order`.

    Args:
        tau: time constant, s.
        dead_time: dead time d >= 0, s (the response starts at ``t0 + d``).
        rms_residual: RMS of ``y - model`` over the samples at ``t >= t0``, in
            the unit of ``y``.
    """

    tau: float
    dead_time: float
    rms_residual: float


def _model(params, s, y0, y1):
    tau, d = params
    u = np.maximum(s - d, 0.0)
    return y1 + (y0 - y1) * np.exp(-u / tau)


def _jacobian(params, s, y0, y1):
    tau, d = params
    u = s - d
    active = u >= 0.0
    e = np.where(active, np.exp(-np.maximum(u, 0.0) / tau), 0.0)
    jac = np.empty((s.size, 2))
    jac[:, 0] = (y0 - y1) * e * np.maximum(u, 0.0) / tau**2
    jac[:, 1] = (y0 - y1) * e / tau
    return jac


def _scalar(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"fit_first_order: {name} must be a finite number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"fit_first_order: {name} must be a finite number, got {value!r}")
    return x


def fit_first_order(t, y, t0, y0, y1) -> FirstOrderFit:
    """Fit ``tau`` and the dead time of a step response (see module docstring).

    Args:
        t: sample times (1-D, finite, non-decreasing), s.
        y: samples (1-D, finite, same length as ``t``).
        t0: time of the step of the target, s.
        y0: value before the step (the initial rest value).
        y1: final value (the new target); must differ from ``y0``.

    Raises:
        ValueError: naming the offending argument, if the inputs are malformed
            or fewer than 5 samples lie at ``t >= t0``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"fit_first_order: t must be 1-D, got shape {t.shape}")
    if y.ndim != 1:
        raise ValueError(f"fit_first_order: y must be 1-D, got shape {y.shape}")
    if y.size != t.size:
        raise ValueError(f"fit_first_order: y must have the same length as t ({t.size}), got {y.size}")
    if not np.all(np.isfinite(t)):
        raise ValueError("fit_first_order: t must be finite (it contains NaN or inf)")
    if not np.all(np.isfinite(y)):
        raise ValueError("fit_first_order: y must be finite (it contains NaN or inf)")
    if np.any(np.diff(t) < 0):
        raise ValueError("fit_first_order: t must be non-decreasing (monotonic)")
    t0 = _scalar("t0", t0)
    y0 = _scalar("y0", y0)
    y1 = _scalar("y1", y1)
    if y1 == y0:
        raise ValueError(f"fit_first_order: y1 must differ from y0 (both {y0!r}); there is no step")
    after = t >= t0
    if np.count_nonzero(after) < MIN_SAMPLES_AFTER_STEP:
        raise ValueError(
            f"fit_first_order: t must have at least {MIN_SAMPLES_AFTER_STEP} samples at or after "
            f"t0={t0!r}, got {np.count_nonzero(after)}"
        )
    s = t[after] - t0
    ys = y[after]
    span = float(s[-1])
    if not span > 0:
        raise ValueError(f"fit_first_order: t must extend beyond t0={t0!r}")

    # Start: log-linear fit over the 10-90 % part of the rise.
    r = (y1 - ys) / (y1 - y0)
    mid = (r > 0.1) & (r < 0.9)
    tau_init, d_init = span / 3.0, 0.0
    if np.count_nonzero(mid) >= 3 and np.ptp(s[mid]) > 0:
        slope, intercept = np.polyfit(s[mid], np.log(r[mid]), 1)
        if slope < 0:
            tau_init = -1.0 / slope
            d_init = float(np.clip(intercept * tau_init, 0.0, span))
    lower = [span * 1e-9, 0.0]
    upper = [np.inf, span]

    def residual(p):
        return _model(p, s, y0, y1) - ys

    best = None
    for start in ((tau_init, d_init), (tau_init, 0.0)):
        x0 = np.clip(np.array(start, dtype=float), [lower[0] * 10, 0.0], [np.inf, span])
        sol = least_squares(
            residual, x0, jac=lambda p: _jacobian(p, s, y0, y1), bounds=(lower, upper),
            method="trf", x_scale=[max(tau_init, span * 1e-6), max(span * 1e-2, 1e-12)],
            xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000,
        )
        if best is None or sol.cost < best.cost:
            best = sol
    tau, dead = (float(v) for v in best.x)
    rms = float(np.sqrt(np.mean(residual(best.x) ** 2)))
    return FirstOrderFit(tau=tau, dead_time=dead, rms_residual=rms)
