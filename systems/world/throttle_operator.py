"""ThrottleOperator: a simulated person at the throttle, watching the robot.

World side: the person sees the true world (the arm, the parts) and which
step of the task is under way, late by a human reaction time, and pushes a
throttle that multiplies the speed model's prediction (``SpeedThrottle``
on the server applies it, within its bound, under the absolute cap). What
they do in each step, and how they learn it from their own failures, is
``rtvla.models.operator`` (``OperatorMemory``: a lever position per step and
a lead distance); this system plays one episode with a fixed memory.

Every ``period`` the person records what is in front of them (the plan's
demonstration time ``s``, which says the step and how far into it the robot
is, and the true tool position) and acts on what they saw ``r`` seconds ago,
``r`` drawn per decision, uniform in ``reaction_mean +- reaction_spread``
(seeded): the step ``p`` they saw, and their lever for it; if the next step's
lever is lower and the tool they saw was within ``lead`` of the end of step
``p`` (the step's goal: where it takes the tool, which the person knows from
the task and the parts they see), they already hold the next step's lever.
The throttle is ``bound ** lever``. They do not see the monitor's
tolerances or contact limits.

Ports:

- input  ``q`` (n, rad): the true arm joints.
- input  ``progress`` (1, s): the plan's demonstration time (executor status ``s``).
- output ``throttle`` (1): the multiplier of the model's speed (state output),
  in ``[1/bound, bound]``; 1 until the person has seen anything.

Args:
    task: a ``rtvla.models.tasks.Task``.
    objects: the episode's true object positions ``{name: (3,)}``.
    memory: an ``OperatorMemory`` (one lever per step of ``task``).
    bound: the throttle's range factor (> 1).
    reaction_mean, reaction_spread: the reaction time (s; mean > spread >= 0).
    seed: seeds the reaction times.
    period: how often the person looks and acts (s).
    kinematics: a ``ToolKinematics`` (one is made if not given).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rtvla.models.arm_kinematics import ToolKinematics


class ThrottleOperator(LeafSystem):
    def __init__(self, task, objects: dict, memory, bound: float, reaction_mean: float = 0.3,
                 reaction_spread: float = 0.1, seed: int = 0, period: float = 0.02, kinematics=None,
                 num_joints: int = 6):
        super().__init__()
        if len(memory.lever) != len(task.phases):
            raise ValueError(f"ThrottleOperator: the memory has {len(memory.lever)} levers, the task "
                             f"{task.name!r} has {len(task.phases)} steps")
        if not (math.isfinite(bound) and bound > 1.0):
            raise ValueError(f"ThrottleOperator: bound must be a finite number > 1, got {bound!r}")
        if not (math.isfinite(reaction_mean) and math.isfinite(reaction_spread)
                and 0 <= reaction_spread < reaction_mean):
            raise ValueError(f"ThrottleOperator: the reaction time must have mean > spread >= 0 s, got mean "
                             f"{reaction_mean!r}, spread {reaction_spread!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"ThrottleOperator: period must be > 0 s, got {period!r}")
        self.task = task
        self.kin = kinematics or ToolKinematics()
        self.goals = task.goals(objects)
        self.ends = task.phase_ends()
        self.levers = np.asarray(memory.lever, float)
        self.lead = float(memory.lead)
        self.bound = float(bound)
        self.reaction = (float(reaction_mean), float(reaction_spread))
        self.seed = int(seed)
        self.period = float(period)
        # What the person saw, oldest first: [t, s, tool x, y, z] for as long as they can lag.
        self._rows = int(math.ceil((reaction_mean + reaction_spread) / period)) + 2
        self._q = self.DeclareVectorInputPort("q", int(num_joints))
        self._s = self.DeclareVectorInputPort("progress", 1)
        self._seen = self.DeclareDiscreteState(np.full(self._rows * 5 + 1, np.nan))  # + decision count
        self._throttle = self.DeclareDiscreteState(np.ones(1))
        self.DeclareStateOutputPort("throttle", self._throttle)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._look_and_act)

    def reaction_time(self, k: int) -> float:
        """The reaction time of decision ``k`` (s): a pure function of (seed, k)."""
        u = np.random.default_rng([self.seed, 8191, int(k)]).random()
        mean, spread = self.reaction
        return mean + spread * (2.0 * u - 1.0)

    def lever_for(self, s: float, tool) -> float:
        """The lever the person holds having seen demonstration time ``s`` and the tool at ``tool``."""
        p = int(min(np.searchsorted(self.ends, s, side="right"), len(self.ends) - 1))
        lever = self.levers[p]
        if p + 1 < len(self.levers) and self.levers[p + 1] < lever:
            if np.linalg.norm(np.asarray(tool) - self.goals[p]) < self.lead:
                lever = self.levers[p + 1]
        return float(lever)

    def _look_and_act(self, context, discrete_state):
        t = context.get_time()
        seen = discrete_state.get_mutable_value(self._seen)
        k = 0 if math.isnan(seen[-1]) else int(seen[-1])
        rows = seen[:-1].reshape(self._rows, 5)
        rows[:-1] = rows[1:].copy()
        rows[-1, 0] = t
        rows[-1, 1] = self._s.Eval(context)[0]
        rows[-1, 2:] = self.kin.position(self._q.Eval(context))
        seen[-1] = k + 1
        # Act on the newest thing seen at least one reaction time ago.
        past = np.flatnonzero(rows[:, 0] <= t - self.reaction_time(k) + 1e-9)
        if past.size:
            row = rows[past[-1]]
            discrete_state.get_mutable_value(self._throttle)[0] = self.bound ** self.lever_for(row[1], row[2:])
