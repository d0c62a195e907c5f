r"""LagMpc: the lag-compensating MPC command stage (paper §4.2, "Spatial Optimization").

Client side, between the executor and the servo, behind the same ports as the
baseline ``ReferenceCommand``. Every servo tick (or every ``solve_every``-th) it

1. estimates where the arm will be when its new command starts to act, from
   the delayed joint reading and the commands sent since
   (``rtvla.models.state_estimator.LagStateEstimator``);
2. solves the paper's QP for the commands ``y_0 .. y_{M-1}`` of every joint
   (``rtvla.models.mpc``: condensed per joint, one of several back-ends)
   so that the *realised* path ``q`` tracks the reference despite the servo
   lag ``q_{k+1} = a q_k + (1 - a) y_k``;
3. sends ``y_0``: within the position range, the velocity and acceleration
   limits and the deviation bound -- or, when the QP is infeasible or its
   solve fails, the relaxation / fallback of ``MpcController`` (deviation
   bound dropped first; then a braking, rate-limited step). Never a command
   outside the range.

Timing (exact; the conventions of ``ChunkExecutor`` and the plants)
-------------------------------------------------------------------
The update at tick ``t_k`` sees every input as it was *before* the updates at
``t_k``, and writes the ``command`` state, which the servo samples at
``t_{k+1}`` and holds on ``(t_{k+1}, t_{k+2}]``. Therefore:

- ``y_0`` is the command for tick ``t_{k+1}``; ``y_j`` for ``t_{k+1+j}``.
- ``q_0`` is the arm's position at ``t_{k+1}`` (when ``y_0`` starts to act),
  *estimated*: the reading the update sees is stamped ``t_{k-1}`` and holds
  ``q(t_{k-1} - t_proprio)``; the commands held since then (this stage's own
  outputs, kept in its state) are replayed through the lag up to ``t_{k+1}``.
- the executor's ``reference`` seen at ``t_k`` was written by its update at
  ``t_{k-1}``: its ``r_i`` is the reference for ``t_{k+i}``. So the QP's target
  for ``q_j`` and ``y_j`` (time ``t_{k+1+j}``) is the executor's ``r_{j+1}``,
  ``j = 0 .. M``; targets past the port's last sample ``r_N`` repeat ``r_N``
  (the plan's last waypoint: the executor pads the same way past the end of
  its plan). With ``M = N`` (default) only ``q_M``'s target is padded.
- ``y_{-1}``, ``y_{-2}`` are the commands the servo holds on
  ``(t_k, t_{k+1}]`` and ``(t_{k-1}, t_k]``: this stage's previous two outputs.

So, as with the baseline (``command`` = the executor's ``r_0`` for the tick
the servo samples it), the command the servo applies at ``t_{k+1}`` is aimed
at the reference for ``t_{k+1}``; the MPC adds no lag of its own.

Bad input: a non-finite value in ``reference`` or ``joint_reading`` raises a
``ValueError`` naming the port, the entry and the time (``on_invalid_input=
"raise"``, default), or with ``"hold"`` the stage brakes its command to rest
(``safe_step`` towards the last command), counts the tick, keeps its estimate.

Ports:

- input  ``reference`` ((N+1) n, rad): the executor's horizon ``r_0 .. r_N``.
- input  ``joint_reading`` (1 + n): ``[stamp, q...]``.
- output ``command`` (n, rad): the position command; a state output port
  (no direct feedthrough, so no algebraic loop).
- output ``status`` (``len(STATUS_FIELDS)`` + 2 n): ``STATUS_FIELDS``, the
  per-joint ``CODE_*`` of the last tick (n), the estimate ``q_0`` it used (n).
  ``code``: the tick's largest; the counters count joint-ticks. A state port.

Per tick: one Python discrete update (cost: ``rtvla.analysis.bench_mpc``,
``docs/results/stage_costs.md``).

Args:
    num_joints: n.
    horizon: N, the reference port's horizon (the executor's).
    period: servo period h (s).
    tau: the lag model's time constant (s).
    t_proprio: the reading's delay (s).
    limits: ``MpcLimits`` (default ``MpcLimits.for_arm(tau)``; n must match).
    weights: ``MpcWeights``.
    backend: ``"dense"`` (default), ``"osqp"`` or ``"acados"``, or a back-end instance.
    solver_horizon: M, the QP's horizon (default N); targets past ``r_N`` are padded.
    solve_every: solve every m-th tick; in between, send the last plan's next command.
    sample_period: the reading's sampling grid (see ``LagStateEstimator``), or None.
    initial_q: rest pose at t = 0: the command history starts there.
    on_invalid_input: ``"raise"`` or ``"hold"``.
    time_budget: wall-clock s per solve before the fallback (None: off; on: results depend on load).
    failure_rate, failure_kind, seed: the ``mpc_failure`` fault (``rtvla.models.mpc.failure``):
        on a tick it hits, the back-end errs or times out (between solves too);
        ``fault_events(context)`` lists them. ``on_mpc_failure``: ``"brake"``, the fallback
        (``CODE_FALLBACK_FAILED``, the authors' client's rate limiting), or ``"plan"``, the
        last solved plan's next command (``CODE_PLAN``) while it lasts, then the fallback.
    backend_options: keyword arguments for the back-end.
    held_readings: extra ticks of command history: a reading held that long
        (dropped readings after it) is still replayed from its own stamp.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rtvla.models.arguments import whole_number
from rtvla.models.faults import FaultEvent
from rtvla.models.mpc.controller import (CODE_HOLD, CODE_OPTIMAL, CODE_PLAN, CODE_RELAXED, MpcController,
                                         priority_interval, safe_step)
from rtvla.models.mpc.failure import KINDS, NAME as FAILURE, tick_failure
from rtvla.models.mpc.problem import MpcLimits, MpcProblem, MpcWeights
from rtvla.models.servo.lag import DEFAULT_TAU
from rtvla.models.state_estimator import LagStateEstimator


class LagMpc(LeafSystem):
    STATUS_FIELDS = ("code", "iterations", "n_optimal", "n_relaxed", "n_fallback", "n_hold")

    def __init__(self, num_joints: int, horizon: int, period: float, tau: float = DEFAULT_TAU, t_proprio: float = 0.05,
                 limits: MpcLimits | None = None, weights: MpcWeights = MpcWeights(), backend="dense",
                 solver_horizon: int | None = None, solve_every: int = 1, sample_period: float | None = None,
                 initial_q=None, on_invalid_input: str = "raise", time_budget: float | None = None,
                 backend_options: dict | None = None, failure_rate: float = 0.0, failure_kind: str = "error",
                 seed: int = 0, on_mpc_failure: str = "brake", held_readings: int = 0):
        super().__init__()
        if not (0.0 <= failure_rate <= 1.0) or failure_kind not in KINDS or on_mpc_failure not in ("brake", "plan"):
            raise ValueError(f"LagMpc: failure_rate must be in [0, 1], failure_kind one of {KINDS} and "
                             f"on_mpc_failure 'brake' or 'plan', got {failure_rate!r}, {failure_kind!r}, "
                             f"{on_mpc_failure!r}")
        self._ride_plan = on_mpc_failure == "plan"
        self.failure = (int(seed), float(failure_rate), failure_kind)
        n = self.num_joints = whole_number(num_joints, "LagMpc: num_joints", 1)
        horizon = whole_number(horizon, "LagMpc: horizon N", 1)
        M = horizon if solver_horizon is None else whole_number(solver_horizon, "LagMpc: solver_horizon", 1)
        solve_every = whole_number(solve_every, "LagMpc: solve_every", 1)
        if on_invalid_input not in ("raise", "hold"):
            raise ValueError(f"LagMpc: on_invalid_input must be 'raise' or 'hold', got {on_invalid_input!r}")
        limits = MpcLimits.for_arm(tau) if limits is None else limits
        if limits.num_joints != n:
            raise ValueError(f"LagMpc: limits are for {limits.num_joints} joints, expected {n}")
        q0 = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"LagMpc: initial_q must be {n} finite values, got {initial_q!r}")
        self.horizon = N = int(horizon)
        self.solver_horizon = M = int(M)
        self.period = h = float(period)
        self.solve_every = int(solve_every)
        self.on_invalid_input = on_invalid_input
        self.initial_q = q0.copy()
        self.problem = MpcProblem(M, h, tau, weights)
        options = dict(backend_options or {})
        if backend == "acados" and self.solve_every > 1:
            options.setdefault("full_plan", True)  # the ticks between solves send the plan
        self.controller = MpcController(self.problem, limits, backend, time_budget, **options)
        self.estimator = LagStateEstimator(h, tau, t_proprio, sample_period=sample_period)
        self.limits = limits
        self._lt = self.controller.limits_tick
        self._L = L = max(self.estimator.history + whole_number(held_readings, "LagMpc: held_readings", 0), 2)
        if self._L != self.estimator.history:
            self.estimator = LagStateEstimator(h, tau, t_proprio, history=L, sample_period=sample_period)
        # Targets for q_0..q_M are the executor's r_1..r_{M+1}, padded with r_N.
        # The parameters, transposed: row q holds parameter q of every joint,
        # so the reference rows are one contiguous copy; the QP gets PT.T.
        self._PT = np.zeros((M + 4, n))
        self._P = self._PT.T
        self._nref = min(M + 1, N)  # reference rows copied; the rest repeat r_N
        self._hist_end = L * n
        self._plan_end = self._hist_end + M * n
        self._nstat = len(self.STATUS_FIELDS)

        self._ref_port = self.DeclareVectorInputPort("reference", (N + 1) * n)
        self._jr_port = self.DeclareVectorInputPort("joint_reading", 1 + n)
        cmd0, status0, mem0 = self._initial_state(q0)
        self._cmd = self.DeclareDiscreteState(cmd0)
        self._status = self.DeclareDiscreteState(status0)
        # memory: [command history (L, n), oldest first | plan (M, n) | plan age, tick count]
        self._mem = self.DeclareDiscreteState(mem0)
        self.DeclareStateOutputPort("command", self._cmd)
        self.DeclareStateOutputPort("status", self._status)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._tick)

    # ----------------------------------------------------------------- state
    def _initial_state(self, q0):
        n, L, M = self.num_joints, self._L, self.solver_horizon
        status = np.zeros(self._nstat + 2 * n)
        status[self._nstat + n:] = q0
        mem = np.concatenate([np.tile(q0, L), np.tile(q0, M), [0.0, 0.0]])
        return q0.copy(), status, mem

    def set_initial_q(self, context, q) -> None:
        """Start (this system's ``context``) at rest at ``q``: every past command was ``q``."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(f"LagMpc.set_initial_q: q must be {self.num_joints} finite values, got {q!r}")
        for group, value in zip((self._cmd, self._status, self._mem), self._initial_state(q)):
            context.SetDiscreteState(group, value)
        self.controller.reset()

    def command_history(self, context) -> np.ndarray:
        """(L, n) the commands the servo holds, oldest first (the last on ``(t_k, t_{k+1}]``)."""
        mem = context.get_discrete_state(self._mem).get_value()
        return mem[:self._hist_end].reshape(self._L, self.num_joints).copy()

    def fault_events(self, context) -> list[FaultEvent]:
        """The ``mpc_failure`` ticks so far (tick k at t = k h), derived from the
        tick count in the state: the draws are a pure function of the tick. A
        tick with invalid input (``on_invalid_input="hold"``) brakes anyway."""
        seed, rate, kind = self.failure
        ticks = int(context.get_discrete_state(self._mem).get_value()[-1]) if rate else 0
        events = []
        for k in range(ticks):
            how = tick_failure(seed, k, rate, kind)
            if how:
                events.append(FaultEvent(FAILURE, k * self.period, k * self.period,
                                         f"servo tick {k}: MPC back-end {how}: fallback"))
        return events

    def _on_initialize(self, context, discrete_state):
        # A new episode: the solver's warm start belongs to the old one.
        self.controller.reset()

    # ------------------------------------------------------------------ tick
    def _tick(self, context, discrete_state):
        # Hot path (every servo tick): two input evaluations, three state
        # views, and as few numpy calls as the solve allows.
        ref = self._ref_port.Eval(context)
        jr = self._jr_port.Eval(context)
        mem = discrete_state.get_mutable_value(self._mem)
        hist = mem[:self._hist_end].reshape(self._L, self.num_joints)
        if not math.isfinite(ref.dot(ref) + jr.dot(jr)):  # NaN or inf anywhere (or |x| > 1e150)
            self._invalid(context, discrete_state, ref, jr, mem, hist)
            return
        status = discrete_state.get_mutable_value(self._status)
        ns, n, M = self._nstat, self.num_joints, self.solver_horizon
        tick = int(mem[-1])
        mem[-1] = tick + 1
        plan = mem[self._hist_end:self._plan_end].reshape(M, n)
        age = int(mem[-2])
        seed, rate, kind = self.failure
        failure = tick_failure(seed, tick, rate, kind) if rate else ""
        # A failed tick rides the last solved plan (on_mpc_failure="plan") while it lasts.
        ride = failure and self._ride_plan and age + 1 < M and (status[0] <= CODE_RELAXED or status[0] == CODE_PLAN)
        if (self.solve_every > 1 and tick % self.solve_every and age + 1 < M and not failure) or ride:
            # Between solves: the plan's next command, re-projected on the limits.
            lo, hi = priority_interval(hist[-1], hist[-2], self._lt)
            y = np.clip(plan[age + 1], lo, hi)
            mem[-2] = age + 1
            status[ns:ns + n] = CODE_PLAN
            status[0] = CODE_PLAN
            status[1] = 0
        else:
            PT = self._PT
            q0 = PT[0]
            q0[:] = self.estimator.estimate(context.get_time() + self.period, jr[0], jr[1:], hist)
            PT[1] = hist[-1]
            PT[2] = hist[-2]
            k = self._nref
            PT[3:3 + k] = ref[n:(k + 1) * n].reshape(k, n)
            if k < M + 1:
                PT[3 + k:] = ref[-n:]
            # A fallback steers to the last plan's next command if that plan was solved, else to r.
            valid = age + 1 < M and (status[0] <= CODE_RELAXED or status[0] == CODE_PLAN)
            res = self.controller.solve(self._P, plan[age + 1] if valid else None, failure)
            y = res.command
            plan[:] = res.plan.T
            mem[-2] = 0.0
            status[ns + n:] = q0
            status[1] = res.total_iterations
            if res.all_optimal:
                status[ns:ns + n] = CODE_OPTIMAL
                status[0] = CODE_OPTIMAL
                status[2] += n
            else:
                codes = res.codes
                status[ns:ns + n] = codes
                status[0] = codes.max()
                status[2] += np.count_nonzero(codes == CODE_OPTIMAL)
                status[3] += np.count_nonzero(codes == CODE_RELAXED)
                status[4] += np.count_nonzero(codes > CODE_RELAXED)
        hist[:-1] = hist[1:]
        hist[-1] = y
        discrete_state.get_mutable_value(self._cmd)[:] = y

    def _invalid(self, context, discrete_state, ref, jr, mem, hist):
        t = context.get_time()
        n = self.num_joints
        for name, v in (("reference", ref), ("joint_reading", jr)):
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                i = int(bad[0])
                if name == "reference":
                    what = f"r_{i // n}[{i % n}]"
                else:
                    what = "stamp" if i == 0 else f"q[{i - 1}]"
                message = (f"LagMpc: input port '{name}' holds a non-finite value at t = {t:.6f} s: "
                           f"{what} = {float(v[i])!r}")
                break
        if self.on_invalid_input == "raise":
            raise ValueError(message)
        y1, y2 = hist[-1].copy(), hist[-2].copy()
        y = safe_step(y1, y1, y2, self._lt)
        hist[:-1] = hist[1:]
        hist[-1] = y
        mem[-1] += 1.0
        mem[-2] = self.solver_horizon  # the plan is void
        discrete_state.get_mutable_value(self._cmd)[:] = y
        status = discrete_state.get_mutable_value(self._status)
        ns = self._nstat
        status[ns:ns + n] = CODE_HOLD
        status[0] = CODE_HOLD
        status[1] = 0
        status[5] += n
