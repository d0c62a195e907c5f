"""ProprioSensor: a joint reading that is ``t_proprio`` old when it is stamped.

The arm's driver reports a joint position stamped ``t`` that actually holds
``q(t - t_proprio)`` (paper, section 3.1). Every servo period ``h`` the sensor
takes a reading stamped with the current tick.

Sampling convention (exact): a discrete plant's output is piecewise constant.
``q(t)`` means the value a sampler sees at instant ``t``, before any discrete
update at ``t`` (the left limit) -- which is also what Drake's loggers record
at ``t``. A value that changes at ``t_{j-1}`` holds on ``(t_{j-1}, t_j]``, so
the reading stamped ``t`` holds ``q(t_j)`` with ``t_j = ceil((t - t_proprio)
/ dt) dt``, i.e. the plant sample ``D = floor(t_proprio / dt)`` plant steps
before ``t``. Before ``t = 0`` the arm rested at its initial position.

A reading stamped ``t_k`` is taken at ``t_k`` and is on the output from just
after that instant, so a sampler at ``t_{k+1}`` sees the reading stamped
``t_k`` (data never arrives before its stamp).

Built from Drake's C++ primitives (a delay line, a clock and a zero-order
hold) so a reading costs no Python callback -- at a 1 ms plant step a Python
history buffer cost more than the arm itself.

Ports:

- input  ``q_true`` (n, rad): the plant's true joint position.
- output ``reading`` (1 + n): ``[stamp (s), q (rad) ...]``; no direct feedthrough.

Args:
    num_joints: n.
    sample_period: the plant's discrete step dt (s); the history's resolution.
    period: the servo period h (s); an integer multiple of ``sample_period``.
    t_proprio: reading delay (s), >= 0.
    initial_q: the rest pose before t = 0 (rad).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, Multiplexer, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

_EPS = 1e-9  # tolerance on floating-point times, far below any physical step


def integer_ratio(num: float, den: float, what: str) -> int:
    """``num / den`` as an int, or a ValueError saying ``what`` is not a multiple."""
    r = num / den
    k = int(round(r))
    if k < 1 or abs(r - k) > 1e-6:
        raise ValueError(f"{what}: {num!r} s is not a positive integer multiple of {den!r} s")
    return k


def clock_source() -> TrajectorySource:
    """A C++ source whose output is the current time (s), for ~30 years."""
    horizon = 1e9
    return TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, horizon], [[0.0, horizon]]))


class ProprioSensor(Diagram):
    def __init__(self, num_joints: int, sample_period: float, period: float, t_proprio: float, initial_q=None):
        super().__init__()
        if not (math.isfinite(t_proprio) and t_proprio >= 0):
            raise ValueError(f"ProprioSensor: t_proprio must be a finite delay >= 0 s, got {t_proprio!r}")
        if not (math.isfinite(sample_period) and sample_period > 0):
            raise ValueError(f"ProprioSensor: sample_period must be > 0 s, got {sample_period!r}")
        self.num_joints = n = int(num_joints)
        self.sample_period = float(sample_period)
        self.period = float(period)
        self.t_proprio = float(t_proprio)
        integer_ratio(period, sample_period, "ProprioSensor: period")
        q0 = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float)
        if q0.shape != (n,):
            raise ValueError(f"ProprioSensor: initial_q must have {n} entries, got {initial_q!r}")
        # Plant steps between the true position and the reading.
        self.delay_steps = D = int(math.floor(t_proprio / sample_period + _EPS))

        b = DiagramBuilder()
        # Each discrete element sampled at dt adds exactly one step for a
        # sampler downstream: a ZeroOrderHold adds 1, DiscreteTimeDelay(d)
        # adds d + 1 (checked exactly in tests/test_proprio_sensor.py).
        if D == 0:
            line = b.AddNamedSystem("pass", _identity(n))
        elif D == 1:
            line = b.AddNamedSystem("delay", ZeroOrderHold(sample_period, n))
        else:
            line = b.AddNamedSystem("delay", DiscreteTimeDelay(sample_period, D - 1, n))
        self._line = line
        clock = b.AddNamedSystem("clock", clock_source())
        mux = b.AddNamedSystem("stamp_and_q", Multiplexer([1, n]))
        hold = b.AddNamedSystem("reading", ZeroOrderHold(period, 1 + n))
        self._hold = hold
        b.Connect(clock.get_output_port(), mux.get_input_port(0))
        b.Connect(line.get_output_port(), mux.get_input_port(1))
        b.Connect(mux.get_output_port(), hold.get_input_port())
        b.ExportInput(line.get_input_port(), "q_true")
        b.ExportOutput(hold.get_output_port(), "reading")
        b.BuildInto(self)
        self.initial_q = q0

    def set_initial_q(self, context, q) -> None:
        """Start (this sensor's own ``context``) as if the arm rested at ``q``
        before t = 0. Drake's primitives start at zero, so a diagram that
        contains this sensor must call this on every new or reset context
        (``ClosedLoop.set_initial_state`` does)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,):
            raise ValueError(f"ProprioSensor.set_initial_q: q must have {self.num_joints} entries, got {q!r}")
        line_ctx = self.GetMutableSubsystemContext(self._line, context)
        if isinstance(self._line, ZeroOrderHold):
            line_ctx.SetDiscreteState(q)
        elif isinstance(self._line, DiscreteTimeDelay):
            line_ctx.SetDiscreteState(np.tile(q, self.delay_steps))  # its buffer holds d + 1 = D samples
        self.GetMutableSubsystemContext(self._hold, context).SetDiscreteState(np.concatenate([[0.0], q]))


def _identity(n: int):
    from pydrake.systems.primitives import PassThrough

    return PassThrough(n)
