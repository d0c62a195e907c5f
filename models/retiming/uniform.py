"""``uniform`` (``UniformSqueeze``) -- the baseline: ``dt_i = dt_ref_i``. It
honours no limit."""

from __future__ import annotations

from rtvla.models.retiming.base import RetimingMethod
from rtvla.models.retiming.result import Retiming


class UniformSqueeze(RetimingMethod):
    """The baseline: ``dt_i = dt_ref_i`` (limits are not applied)."""

    name = "uniform"

    def _solve(self, w, dt_ref):
        return {"step_durations": dt_ref}


def uniform_squeeze(waypoints, dt_demo: float, speed_factors) -> Retiming:
    """The baseline: step i lasts ``dt_demo / speed_factors[i]``.

    Args:
        waypoints: (H, n) joint positions (finite; only checked, not used).
        dt_demo: demonstration step (s).
        speed_factors: (H-1,) per-step speed-up factors (> 0).
    """
    return UniformSqueeze()(waypoints, dt_demo, speed_factors)

