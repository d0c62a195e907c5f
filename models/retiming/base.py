"""``RetimingMethod``: what every retiming method shares (the limits, input
checks, timing and the ``Retiming`` it returns); a method supplies ``_solve``."""

from __future__ import annotations

import time

import numpy as np

from rtvla.models.retiming.chunk import check_chunk, check_waypoints, reference_durations
from rtvla.models.retiming.errors import RetimingError
from rtvla.models.retiming.limits import RetimingLimits
from rtvla.models.retiming.result import Retiming, frozen


class RetimingMethod:
    """A retiming method: ``retime(waypoints, dt_ref) -> Retiming``.

    Args:
        limits: ``RetimingLimits`` (default: ``RetimingLimits()``).
    """

    name = "base"

    def __init__(self, limits: RetimingLimits | None = None):
        if limits is None:
            limits = RetimingLimits()
        if not isinstance(limits, RetimingLimits):
            raise RetimingError(f"{type(self).__name__}: limits must be a RetimingLimits, got {type(limits).__name__}")
        self.limits = limits

    def __call__(self, waypoints, dt_demo: float, speed_factors) -> Retiming:
        """Retime with reference durations ``dt_demo / speed_factors``."""
        w = check_waypoints(waypoints)
        return self.retime(w, reference_durations(dt_demo, speed_factors))

    def retime(self, waypoints, dt_ref, **options) -> Retiming:
        """New step durations for ``waypoints`` (H, n) given the per-step
        reference durations ``dt_ref`` (H-1,) in seconds."""
        t0 = time.perf_counter()
        w, dt = check_chunk(waypoints, dt_ref)
        w = frozen(w)
        fields = self._solve(w, dt, **options)
        fields.setdefault("status", "solved")
        out = Retiming(method=self.name, waypoints=w, solve_time=time.perf_counter() - t0, **fields)
        if not (np.isfinite(out.step_durations) & (out.step_durations > 0)).all():  # never hand out a NaN
            raise RetimingError(f"{self.name}: produced invalid step durations {out.step_durations!r}")
        return out

    def _solve(self, w: np.ndarray, dt_ref: np.ndarray) -> dict:
        raise NotImplementedError

