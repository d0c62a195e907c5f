"""What-if: the cycle time a segmented run predicts after a change of hardware or model.

Each instant of the run keeps or changes its duration by what bounds it
(``rtvla.analysis.bound.segment``), the speed the adapter asks for being fixed:

- slack: unchanged (nothing held it; the adapter's speed stays);
- control-bound (at the control's speed limit, or waiting for a chunk):
  the control's limit ``u_R / D`` scales with ``1 / D``, so the time scales
  with ``D' / D`` (``buried_prefix`` before and after the change);
- motion-bound by the retimer's step bound: the step is ``dt_min`` (or the
  velocity limit's ``|dq| / v_max``); the speed becomes
  ``min(asked, dt_demo / dt_min')``, the time scales with the old speed over
  the new (``|dq| / v_max``: ``1 / k_v``);
- motion-bound by a joint's velocity, acceleration or jerk (whichever is
  nearest its limit): time-scaling a path by ``c`` scales them by ``c``,
  ``c^2``, ``c^3``, so limits ``k`` times higher scale the time by ``1 / k``,
  ``1 / sqrt(k)``, ``1 / cbrt(k)``;
- motion-bound by the task's tool limit: unchanged (the part does not change).

``predict_cycle(seg, before, after)`` returns the predicted duration of the
analysed run (s) under scenario ``after``; ``before`` is the run's scenario.
"""

from __future__ import annotations

import numpy as np

from rtvla.analysis.bound.motion import motion_limits
from rtvla.analysis.bound.segment import MARGIN
from rtvla.analysis.bound.usable_chunk import buried_prefix, effective_speed, phase_speed_limits


def predict_cycle(seg, before, after, margin: float = MARGIN) -> float:
    h = before.servo_period
    cls = seg["cls"].to_numpy()
    factor = np.ones(len(seg))
    lim0, lim1 = motion_limits(before), motion_limits(after)
    k = {"v": float(np.min(lim1.velocity / lim0.velocity)), "a": float(np.min(lim1.acceleration / lim0.acceleration)),
         "j": float(np.min(lim1.jerk / lim0.jerk))}
    # Control-bound: the control's speed limit scales with 1 / D.
    control = cls == "control"
    factor[control] = buried_prefix(after) / buried_prefix(before)
    motion = cls == "motion"
    ratios = seg[["r_v", "r_a", "r_j"]].to_numpy(float)
    by_joint = ratios.max(axis=1) >= 1.0 - margin
    tool = seg["r_tool"].to_numpy(float) >= 1.0 - margin if "r_tool" in seg else np.zeros(len(seg), bool)
    step = seg["step_at_bound"].to_numpy(bool)
    # A joint limit: time scales with the limit nearest to binding.
    which = np.argmax(ratios, axis=1)
    joint_factor = np.array([1.0 / k["v"], 1.0 / np.sqrt(k["a"]), 1.0 / np.cbrt(k["j"])])[which]
    m = motion & by_joint & ~tool & ~step
    factor[m] = joint_factor[m]
    # The retimer's step bound: the asked speed, capped by the new dt_min (and v_max).
    asked = phase_speed_limits(before)["speed"].to_numpy(float)[seg["phase_index"].to_numpy(int)]
    m = motion & step & ~tool
    if m.any():
        old = np.array([effective_speed(before, a) for a in asked[m]])
        new = np.array([effective_speed(after, a) for a in asked[m]])
        factor[m] = old / new / np.where(by_joint[m] & (which[m] == 0), k["v"], 1.0)
    return float(np.sum(factor) * h)
