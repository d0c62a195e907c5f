"""ServoEffects: the effects ``rtvla gap`` fitted, in the Drake plant path.

Opt-in (a scenario's ``plant.effects``), so a Python system: it costs one
discrete update and a few output evaluations per plant step. Placed around
the plant::

    command stage --command--> ServoEffects --command_out--> plant (LagPlant / ArmPlant)
                                   ^ q_plant                   |
                                   +---------------------------+ q
    ServoEffects --q_link--> camera (world), task monitor      (the link side)
    ServoEffects --q_read--> ProprioSensor                     (what the encoder reads)

Each effect acts where its cause is, in the stages and with the arithmetic
of ``rtvla.models.servo.effects`` (which the gap replay,
``rtvla.analysis.gap.model``, runs too; checked per effect in
``tests/test_servo_effects.py``):

- *dynamics*: every servo period h the system takes one step ``dq`` of the
  effect servo from the plant's ``q`` (``dynamics_step``) and sends the
  target that makes the nominal first-order lag (``a = exp(-h / tau)``) take
  that step, ``y' = q + dq / (1 - a)``. LagPlant then follows the effect
  servo to rounding; ArmPlant, whose servo approximates that lag,
  approximately.
- *output*: the link side, ``q_link`` (backlash, then gravity sag at the
  plant's ``q``).
- *reading*: only what the sensor reads, ``q_read``: ``q_link`` delayed by
  ``d`` per joint and quantised. A negative ``d`` (the scenario's t_proprio
  was too long) cannot be a causal delay here: the caller shortens the
  sensor's t_proprio by ``reading_shift`` (whole servo periods) and this
  system delays by ``d + reading_shift`` >= 0.

Ports:

- input  ``command`` (n, rad): the command stage's target ``y``.
- input  ``q_plant`` (n, rad): the plant's ``q`` (no feedthrough in the plant,
  so the loop through ``command_out`` is not algebraic).
- output ``command_out`` (n, rad): the target for the plant; ``y`` itself
  when no dynamics effect is present. Feedthrough from both inputs.
- output ``q_link`` (n, rad): the link position (output effects applied).
- output ``q_read`` (n, rad): the position the encoder reads (before the
  sensor's own t_proprio).

State (one discrete group, updated every ``sample_period``): the second-order
velocity, the previous step, the stuck flags, the backlash's link position,
the history of ``q_link`` for the delay; the dynamics part is updated every
``period`` only. Parameters are per joint (a list of n, or one value for all).

Args:
    num_joints: n.
    effects: ``{name: {param: values}}`` (names and parameters of
        ``rtvla.models.servo.effects.PARAMS``, SI units).
    tau: the nominal lag time constant of the plant (s).
    period: the servo period h (s).
    sample_period: the plant's output step (h for LagPlant, plant_step for
        ArmPlant); the history's resolution.
    initial_q: the rest pose (rad).
    gravity: ``q -> g(q)`` (N m), required by ``gravity_sag``.
    reading_shift: extra delay added to every joint's dead time (s; see above).
    windows: ``((t_start, t_end), ...)``: the dynamics effects act only
        inside these windows (the ``effort_saturation`` fault on LagPlant);
        outside them the command passes unchanged. Empty: always.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from rtvla.models.arguments import positive_finite, whole_number
from rtvla.models.servo.effects import (Dynamics, backlash, check_effects, dynamics_step, has_dynamics, quantise,
                                        split_delay)
from rtvla.models.faults import FaultEvent, in_window
from rtvla.models.servo.lag import pole
from rtvla.systems.plant.effort_limit import window_events


class ServoEffects(LeafSystem):
    def __init__(self, num_joints: int, effects: dict, tau: float, period: float, sample_period: float = None,
                 initial_q=None, gravity=None, reading_shift: float = 0.0, windows=()):
        super().__init__()
        n = self.num_joints = whole_number(num_joints, "ServoEffects: num_joints", 1)
        if not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"ServoEffects: tau must be a finite number > 0 s, got {tau!r}")
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"ServoEffects: period must be a finite number > 0 s, got {period!r}")
        sp = positive_finite(period if sample_period is None else sample_period, "ServoEffects: sample_period")
        ratio = period / sp
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"ServoEffects: period {period!r} s is not a whole multiple of sample_period {sp!r} s")
        self.effects = eff = check_effects(effects, n)
        if "gravity_sag" in eff and gravity is None:
            raise ValueError("ServoEffects: gravity_sag needs the gravity torques g(q) (gravity=)")
        self.period, self.sample_period, self.ratio = float(period), sp, int(round(ratio))
        self.tau = float(tau)
        self.a_nominal = pole(period, tau)
        self.gravity = gravity
        self.initial_q = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float).copy()
        if self.initial_q.shape != (n,):
            raise ValueError(f"ServoEffects: initial_q must have {n} entries, got {initial_q!r}")
        self.has_dynamics = has_dynamics(eff)
        self._dynamics = Dynamics.of(eff, n, tau, period)
        self.windows = tuple((float(a), float(b)) for a, b in windows)
        self._free = Dynamics.of({}, n, tau, period)  # outside the windows: the nominal lag
        # The reading delay in sample steps: whole part m, fraction f.
        d = eff["dead_time"]["d"] + reading_shift if "dead_time" in eff else np.zeros(n)
        if np.any(d < -1e-12):
            raise ValueError(f"ServoEffects: dead_time.d + reading_shift must be >= 0 (a causal delay), got "
                             f"{d.tolist()}; use reading_shift()")
        self._m, self._f = split_delay(np.maximum(d, 0.0), sp)
        self._hist = int(self._m.max() + 1) if "dead_time" in eff else 0
        # State layout: [tick, v, dq_prev, stuck, x_backlash, hist (hist * n)].
        self._size = 1 + 4 * n + self._hist * n
        self._command = self.DeclareVectorInputPort("command", n)
        self._q = self.DeclareVectorInputPort("q_plant", n)
        self.DeclareDiscreteState(self._initial_state(self.initial_q))
        self.DeclarePeriodicDiscreteUpdateEvent(sp, 0.0, self._update)
        self.DeclareVectorOutputPort("command_out", n, self._calc_command)
        self.DeclareVectorOutputPort("q_link", n, self._calc_link)
        self.DeclareVectorOutputPort("q_read", n, self._calc_read)

    # ------------------------------------------------------------ state

    def _initial_state(self, q) -> np.ndarray:
        n = self.num_joints
        x = np.zeros(self._size)
        x[1 + 3 * n:1 + 4 * n] = q  # the link rests where the motor is
        if self._hist:
            x[1 + 4 * n:] = np.tile(self._link_from(q, q), self._hist)
        return x

    def set_initial_q(self, context, q) -> None:
        """Rest at ``q`` (this system's own context)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,):
            raise ValueError(f"ServoEffects.set_initial_q: q must have {self.num_joints} entries, got {q!r}")
        context.SetDiscreteState(self._initial_state(q))

    def rest_reading(self, q) -> np.ndarray:
        """``q_read`` of an arm resting at ``q`` (the sensor's history before t = 0)."""
        r = self._link_from(np.asarray(q, dtype=float), np.asarray(q, dtype=float))
        if "quantisation" in self.effects:
            r = quantise(r, self.effects["quantisation"]["delta"])
        return r

    def _parts(self, x):
        n = self.num_joints
        return (x[1:1 + n], x[1 + n:1 + 2 * n], x[1 + 2 * n:1 + 3 * n] > 0.5, x[1 + 3 * n:1 + 4 * n],
                x[1 + 4 * n:].reshape(self._hist, n) if self._hist else None)

    # ------------------------------------------------------------ dynamics

    def _is_servo_tick(self, x) -> bool:
        return int(round(x[0])) % self.ratio == 0

    def _dynamics_now(self, context) -> Dynamics:
        if not self.windows or in_window(self.windows, context.get_time()):
            return self._dynamics
        return self._free

    def fault_events(self, context) -> list[FaultEvent]:
        """The windows begun so far (``effort_saturation``), if any."""
        return window_events(self.windows, context.get_time(), detail="servo acceleration saturated")

    def _calc_command(self, context, output: BasicVector) -> None:
        y = self._command.Eval(context)
        if not self.has_dynamics or self._dynamics_now(context) is self._free:
            output.SetFromVector(y)
            return
        q = self._q.Eval(context)
        x = context.get_discrete_state_vector().value()
        v, dq_prev, stuck, _, _ = self._parts(x)
        dq, _, _ = dynamics_step(self._dynamics_now(context), q, y, v, dq_prev, stuck)
        output.SetFromVector(q + dq / (1.0 - self.a_nominal))

    # ------------------------------------------------------------ link and reading

    def _link_from(self, q, x_bl):
        eff = self.effects
        x_bl = self._backlash(q, x_bl)
        if "gravity_sag" in eff:
            return x_bl + eff["gravity_sag"]["c"] * np.asarray(self.gravity(q), dtype=float)
        return x_bl

    def _backlash(self, q, x_bl):
        if "backlash" not in self.effects:
            return q
        return backlash(q, x_bl, self.effects["backlash"]["b"])

    def _link(self, context):
        q = self._q.Eval(context)
        x = context.get_discrete_state_vector().value()
        return self._link_from(q, self._parts(x)[3])

    def _calc_link(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._link(context))

    def _calc_read(self, context, output: BasicVector) -> None:
        r = self._link(context)
        if self._hist:
            hist = self._parts(context.get_discrete_state_vector().value())[4]
            stack = np.vstack([r[None, :], hist])  # stack[i]: q_link i sample steps ago
            j = np.arange(self.num_joints)
            r = (1.0 - self._f) * stack[self._m, j] + self._f * stack[np.minimum(self._m + 1, self._hist), j]
            r = np.where(self._f == 0.0, stack[self._m, j], r)
        if "quantisation" in self.effects:
            r = quantise(r, self.effects["quantisation"]["delta"])
        output.SetFromVector(r)

    def _update(self, context, discrete_state) -> None:
        n = self.num_joints
        x = context.get_discrete_state_vector().value().copy()
        q = self._q.Eval(context)
        v, dq_prev, stuck, x_bl, hist = self._parts(x)
        if self.has_dynamics and self._is_servo_tick(x):
            dq, v, stuck = dynamics_step(self._dynamics_now(context), q, self._command.Eval(context), v, dq_prev,
                                         stuck)
            x[1:1 + n], x[1 + n:1 + 2 * n], x[1 + 2 * n:1 + 3 * n] = v, dq, stuck
        link = self._link_from(q, x_bl)
        x[1 + 3 * n:1 + 4 * n] = self._backlash(q, x_bl)
        if self._hist:
            x[1 + 4 * n:] = np.concatenate([link, hist[:-1].ravel()]) if self._hist > 1 else link
        x[0] += 1.0
        discrete_state.get_mutable_vector().SetFromVector(x)
