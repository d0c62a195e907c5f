"""PlantPorts: what a plant's ``add_*`` function returns to its caller.

Every plant path (``add_lag_plant``, ``add_arm_plant``, and either of them
wrapped by ``add_servo_effects``) adds its leaves to the caller's
``DiagramBuilder`` and answers with the same handles, so the closed loop
wires them one way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from pydrake.systems.framework import InputPort, OutputPort


@dataclass(frozen=True)
class PlantPorts:
    """Ports of a plant built into the caller's builder.

    Attributes:
        command: input (n, rad), the position target ``y``.
        q: output (n, rad), the link position (what the world and the camera see).
        v: output (n, rad/s), the joint velocity.
        q_read: output (n, rad), the position the encoder reads (``q`` unless
            servo effects change the reading).
        num_joints: n.
        set_initial_q: ``(root_context, q)``: put the plant at rest at ``q``
            (its leaves' contexts are found from the root's).
        rest_reading: ``q -> q_read`` of the plant resting at ``q`` (None: ``q``).
        reading_shift: take this off the sensor's ``t_proprio`` (s; see
            ``rtvla.models.servo.effects.reading_shift``).
    """

    command: InputPort
    q: OutputPort
    v: OutputPort
    q_read: OutputPort
    num_joints: int
    set_initial_q: Callable[[object, np.ndarray], None]
    rest_reading: Optional[Callable[[np.ndarray], np.ndarray]] = None
    reading_shift: float = 0.0

    def reading_at_rest(self, q) -> np.ndarray:
        """``q_read`` of the plant resting at ``q`` (the sensor's history before t = 0)."""
        q = np.asarray(q, dtype=float)
        return q if self.rest_reading is None else self.rest_reading(q)
