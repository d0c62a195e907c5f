"""ScriptedPathPolicy: a chunk model that follows a demonstration path.

The baseline chunk source for ``AsyncPolicy``: it is told where along the
demonstration the plan will be when its chunk starts (``s_start``, the end of
the prefix that runs while it thinks) and returns the next ``H`` waypoints of
the demonstration at the demonstration step ``dt_demo``. It is exact (no
perception error, no drift along the horizon), so any tracking error in an
episode driven by it comes from timing, retiming and the servo -- which is
what the closed-loop studies of the timing stack need. The surrogate VLA
(perception from delayed frames, an unreliable tail) plugs into the same
interface.
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.models.arguments import whole_number
from rtvla.models.demo_path import DemoPath


class ScriptedPathPolicy:
    """Chunks of ``horizon`` waypoints of ``path`` at ``dt_demo``.

    Args:
        path: the demonstration.
        horizon: H, waypoints per chunk (>= 2).
        dt_demo: demonstration step between waypoints (s, > 0).
    """

    def __init__(self, path: DemoPath, horizon: int, dt_demo: float):
        whole_number(horizon, "ScriptedPathPolicy: horizon H", 2)
        if not (math.isfinite(dt_demo) and dt_demo > 0):
            raise ValueError(f"ScriptedPathPolicy: dt_demo must be > 0 s, got {dt_demo!r}")
        self.path = path
        self.horizon = int(horizon)
        self.dt_demo = float(dt_demo)
        self.num_joints = path.num_joints
        self._steps = self.dt_demo * np.arange(self.horizon)

    def make_chunk(self, s_start: float, q_start, frame_content, reading) -> np.ndarray:
        """(H, n) waypoints: ``q_start``, then ``path(s_start + i * dt_demo)``
        for i >= 1, held at the path's end.

        Waypoint 0 is the request's prefix end itself, not ``path(s_start)``:
        the plan interpolates linearly between waypoints, so where a path
        corner falls inside the step being spliced the two differ (by a few
        mrad), and starting anywhere but where the plan is would be a jump."""
        w = self.path(s_start + self._steps)
        w[0] = np.asarray(q_start, dtype=float)
        return w
