"""TaskMonitor: judges a task on the true world state, tick by tick.

Success is judged on the *true* arm (never on what the policy believes,
docs/design.md, The task world). The monitor follows the plan's progress (the executor's
demonstration time ``s``) through the task's phases; when the plan leaves a
phase, it checks the true tool position against that phase's goal (the true
object position plus the phase's offset); while a phase with a contact limit
runs, it checks the true tool speed and acceleration. The first violation
ends the episode as a failure, with its time, phase and cause:

- ``tolerance missed``: the tool was farther than the phase's tolerance from
  its goal when the phase ended;
- ``contact too fast``: tool speed above ``max_speed`` or acceleration above
  ``max_accel`` during the phase;
- ``timeout``: the task was not done by ``time_limit``;
- ``policy timeout``: the executor reported that the policy missed its deadline.

Ports:

- input  ``q`` (n, rad), ``v`` (n, rad/s): the true arm state.
- input  ``progress`` (1, s): the plan's demonstration time (executor status ``s``).
- input  ``policy_timeout`` (1): > 0.5 once the policy has missed its deadline.
- output ``status`` (state output, ``STATUS_FIELDS``): ``outcome`` (0 running,
  1 success, -1 failure), ``phase`` (index of the running phase), ``progress``
  (fraction of phases passed), ``failure_time`` (s), ``failure_phase``
  (index), ``failure_cause`` (index into ``CAUSES``), ``error`` (the last
  checked tool distance from its goal, m), ``peak_speed`` (largest tool speed
  in a speed-limited phase so far, m/s).

The tool's speed is the finite difference of its position over the servo
period (forward kinematics every tick of a limited phase only; elsewhere
the monitor costs one input read per tick).

Args:
    task: a ``rtvla.models.tasks.Task``.
    objects: the episode's true object positions ``{name: (3,)}``.
    period: servo period h (s).
    time_limit: when the episode times out (s).
    kinematics: a ``ToolKinematics`` (one is made if not given).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rtvla.models.arm_kinematics import ToolKinematics

CAUSES = ("", "tolerance missed", "contact too fast", "timeout", "policy timeout")
RUNNING, SUCCESS, FAILURE = 0.0, 1.0, -1.0


class TaskMonitor(LeafSystem):
    STATUS_FIELDS = ("outcome", "phase", "progress", "failure_time", "failure_phase", "failure_cause",
                     "error", "peak_speed")

    def __init__(self, task, objects: dict, period: float, time_limit: float, kinematics=None, num_joints=6):
        super().__init__()
        if not (np.isfinite(time_limit) and time_limit > 0):
            raise ValueError(f"TaskMonitor: time_limit must be > 0 s, got {time_limit!r}")
        missing = [o for o in task.object_names if o not in objects]
        if missing:
            raise ValueError(f"TaskMonitor: no position given for objects {missing}")
        self.task = task
        self.goals = task.goals(objects)
        self.ends = task.phase_ends()
        self._ends_list = self.ends.tolist()
        self.period = float(period)
        self.time_limit = float(time_limit)
        self.kin = kinematics or ToolKinematics()
        self._limited = np.array([p.max_speed is not None or p.max_accel is not None for p in task.phases])
        n = int(num_joints)
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._s = self.DeclareVectorInputPort("progress", 1)
        self._timeout = self.DeclareVectorInputPort("policy_timeout", 1)
        status0 = np.zeros(len(self.STATUS_FIELDS))
        status0[3:6] = [np.nan, -1, 0]
        self._status = self.DeclareDiscreteState(status0)
        # Tool velocity memory for the acceleration check: [valid, vx, vy, vz, px, py, pz].
        self._mem = self.DeclareDiscreteState(np.zeros(7))
        self.DeclareStateOutputPort("status", self._status)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._tick)

    def _fail(self, st, t, phase, cause, error=None):
        st[0] = FAILURE
        st[3], st[4], st[5] = t, phase, CAUSES.index(cause)
        if error is not None:
            st[6] = error

    def _tick(self, context, discrete_state):
        st = discrete_state.get_mutable_value(self._status)
        if st[0] != RUNNING:
            return
        t = context.get_time()
        s = self._s.Eval(context).item(0)
        cur = int(st[1])
        # Hot path: most ticks the plan is still inside the current phase.
        new = cur if s < self._ends_list[cur] else int(np.searchsorted(self.ends, s, side="right"))
        if new > cur:
            pos = self.kin.position(self._q.Eval(context))
            # Every phase the plan has left must have reached its goal.
            for p in range(cur, new):
                d = pos - self.goals[p]
                err = math.sqrt(d.dot(d))  # = np.linalg.norm, without its ~2 us of wrapper
                st[6] = err
                if err > self.task.phases[p].tolerance:
                    self._fail(st, t, p, "tolerance missed", err)
                    return
            st[1] = min(new, len(self.ends) - 1)
            st[2] = new / len(self.ends)
            discrete_state.get_mutable_value(self._mem)[0] = 0.0
            if new >= len(self.ends):
                st[0] = SUCCESS
                return
            cur = new
        if self._limited[cur]:
            self._check_contact(context, discrete_state, st, t, cur)
            if st[0] != RUNNING:
                return
        if self._timeout.Eval(context).item(0) > 0.5:
            self._fail(st, t, cur, "policy timeout")
        elif t >= self.time_limit:
            self._fail(st, t, cur, "timeout")

    def _check_contact(self, context, discrete_state, st, t, p):
        phase = self.task.phases[p]
        mem = discrete_state.get_mutable_value(self._mem)
        pos = self.kin.position(self._q.Eval(context))
        if mem[0] > 0.5:
            vel = (pos - mem[4:7]) / self.period
            speed = math.sqrt(vel.dot(vel))  # = np.linalg.norm (its 1-D formula), cheaper per tick
            st[7] = max(st[7], speed)
            if phase.max_speed is not None and speed > phase.max_speed:
                self._fail(st, t, p, "contact too fast")
                return
            if phase.max_accel is not None and mem[0] > 1.5:
                dv = vel - mem[1:4]
                acc = math.sqrt(dv.dot(dv)) / self.period
                if acc > phase.max_accel:
                    self._fail(st, t, p, "contact too fast")
                    return
            mem[1:4] = vel
            mem[0] = 2.0
        else:
            mem[0] = 1.0
        mem[4:7] = pos
