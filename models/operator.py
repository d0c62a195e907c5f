"""A person at the throttle: what they remember and how they learn (paper, section 5.2).

The person watches the robot run a task whose steps they know (they see
which step is under way, the arm, the parts), pushes a throttle that speeds
the robot up or slows it down relative to what the current speed model says,
and after each episode is shown its time against the day's target. They do
not know the monitor's tolerances or contact limits: all they learn comes
from their own failures (an intervention: they saw a part go wrong in a
step) and from the times they are shown.

``OperatorMemory`` is what they carry from one episode to the next, and from
one day to the next:

- ``lever`` (one per step of the task, in [-1, 1]): where they hold the
  throttle in that step; the throttle is ``bound ** lever`` times the
  model's prediction (``ThrottleConfig.bound``), so -1 is "as slow as the
  throttle goes", 0 "as the model says", 1 "as fast as it goes".
- ``lead`` (m): how far from the end of a step (the tool's distance to
  where the step takes it) they already hold the next step's lever when
  that one is slower: a person slows down *before* a delicate step.

The learning rule (``learn``), after each episode, from what the person
saw (the interventions: the step each happened in and how far into it) and
the episode's time against the target:

1. A step that failed: ``lever -= FAIL_STEP`` (slow down there next time).
   If it failed early in the step (the first ``EARLY`` of its length), the
   person came in too fast: ``lead *= LEAD_GROWTH`` (up to ``LEAD_MAX``).
2. The target was missed (the episode, interventions' cost included, took
   longer): every step that did not fail gets ``lever += PUSH`` (push harder
   where it went well); target beaten: ``lever += PUSH_BEATEN`` there (keep
   optimising, more carefully).
3. A step that failed stays ``COOLDOWN`` episodes without pushes (a person
   remembers a recent failure).

Across days the memory carries over unchanged, but the model under it is
new: it has learnt the speeds the person chose, so the same lever is now
relative to a faster base ("the operator faces a higher base velocity and
continues", section 5.2). The day's target (``daily_target``) is
``TARGET_GAIN`` x the median episode time of the previous day's completed
episodes (the first day: of its first episode).

Numbers are our estimate of a careful person's habits, not measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

FAIL_STEP = 0.5
PUSH = 0.25
PUSH_BEATEN = 0.1
EARLY = 0.3
LEAD_START = 0.02  # m
LEAD_GROWTH = 1.5
LEAD_MAX = 0.08  # m
COOLDOWN = 3
TARGET_GAIN = 0.95


@dataclass(frozen=True)
class OperatorMemory:
    """What the person remembers (see the module docstring).

    Args:
        lever: per step of the task, in [-1, 1].
        lead: m, >= 0.
        cooldown: per step, episodes left without a push after a failure there.
    """

    lever: tuple
    lead: float = LEAD_START
    cooldown: tuple = ()

    def __post_init__(self):
        lever = tuple(float(x) for x in self.lever)
        if not lever or not all(math.isfinite(x) and -1.0 <= x <= 1.0 for x in lever):
            raise ValueError(f"OperatorMemory.lever must be one value in [-1, 1] per step, got {self.lever!r}")
        cooldown = tuple(int(x) for x in self.cooldown) or (0,) * len(lever)
        if len(cooldown) != len(lever) or min(cooldown) < 0:
            raise ValueError(f"OperatorMemory.cooldown must be one count >= 0 per step, got {self.cooldown!r}")
        if not (math.isfinite(self.lead) and self.lead >= 0):
            raise ValueError(f"OperatorMemory.lead must be >= 0 m, got {self.lead!r}")
        object.__setattr__(self, "lever", lever)
        object.__setattr__(self, "cooldown", cooldown)
        object.__setattr__(self, "lead", float(self.lead))

    @staticmethod
    def fresh(num_steps: int) -> "OperatorMemory":
        """A person who has not driven this task yet: the lever at "as the model says"."""
        return OperatorMemory(lever=(0.0,) * int(num_steps))

    def as_dict(self) -> dict:
        return {"lever": list(self.lever), "lead": self.lead, "cooldown": list(self.cooldown)}

    @staticmethod
    def from_dict(d: dict) -> "OperatorMemory":
        return OperatorMemory(lever=tuple(d["lever"]), lead=float(d["lead"]), cooldown=tuple(d.get("cooldown", ())))


def learn(memory: OperatorMemory, failures: list, step_starts, step_ends, episode_time: float,
          target: float) -> OperatorMemory:
    """The memory after one episode (the rule of the module docstring).

    Args:
        memory: before the episode.
        failures: what the person saw go wrong: ``[(step index, demonstration
            time s at the failure)]`` (one per intervention).
        step_starts, step_ends: (P,) demonstration times at which each step
            starts and ends (s): the person knows how long a step is.
        episode_time: the time they were shown (s; nan if the episode did not finish).
        target: the day's target (s).
    """
    lever = np.array(memory.lever)
    cooldown = np.maximum(np.array(memory.cooldown) - 1, 0)
    lead = memory.lead
    failed = np.zeros(lever.size, dtype=bool)
    for step, s in failures:
        step = int(step)
        failed[step] = True
        length = step_ends[step] - step_starts[step]
        if (s - step_starts[step]) < EARLY * length:
            lead = min(lead * LEAD_GROWTH, LEAD_MAX)
    lever[failed] -= FAIL_STEP
    cooldown[failed] = COOLDOWN
    beaten = math.isfinite(episode_time) and episode_time <= target
    push = (~failed) & (cooldown == 0)
    lever[push] += PUSH_BEATEN if beaten else PUSH
    return replace(memory, lever=tuple(np.clip(lever, -1.0, 1.0)), lead=lead, cooldown=tuple(cooldown))


def daily_target(previous_times, first_time: float | None = None) -> float:
    """The day's target (s): ``TARGET_GAIN`` x the median of the previous
    day's completed episode times; on the first day (none), of ``first_time``."""
    times = [t for t in previous_times if math.isfinite(t)]
    if times:
        return TARGET_GAIN * float(np.median(times))
    if first_time is None or not math.isfinite(first_time):
        return math.inf
    return TARGET_GAIN * float(first_time)
