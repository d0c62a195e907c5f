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

Built from Drake's C++ primitives (holds, delay lines and a clock), mostly
at the servo period, so a reading costs no Python callback -- at a 1 ms
plant step a Python history buffer cost more than the arm itself.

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
from pydrake.systems.framework import DiagramBuilder

from rtvla.systems.primitive_diagram import PrimitiveDiagram
from pydrake.systems.primitives import AffineSystem, DiscreteTimeDelay, Multiplexer, PassThrough, ZeroOrderHold

_EPS = 1e-9  # tolerance on floating-point times, far below any physical step


def integer_ratio(num: float, den: float, what: str) -> int:
    """``num / den`` as an int, or a ValueError saying ``what`` is not a multiple."""
    r = num / den
    k = int(round(r))
    if k < 1 or abs(r - k) > 1e-6:
        raise ValueError(f"{what}: {num!r} s is not a positive integer multiple of {den!r} s")
    return k


def tick_clock(period: float) -> AffineSystem:
    """A C++ clock for the servo grid: a discrete counter whose output, as a
    sampler at the tick ``t_k = k h`` sees it, is exactly ``k * h`` (the same
    floating-point value as Drake's own event time for that tick). Cheaper
    than a TrajectorySource, whose polynomial evaluation costs ~10 us."""
    return AffineSystem(A=[[1.0]], B=np.zeros((1, 0)), f0=[1.0], C=[[period]], D=np.zeros((1, 0)), y0=[0.0],
                        time_period=period)


class ProprioSensor(PrimitiveDiagram):
    def __init__(self, num_joints: int, sample_period: float, period: float, t_proprio: float, initial_q=None):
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
        # Plant steps between the true position and the reading, split into
        # whole servo periods m and a remainder of r plant steps.
        self.delay_steps = D = int(math.floor(t_proprio / sample_period + _EPS))
        ratio = integer_ratio(period, sample_period, "ProprioSensor: period")
        m, r = divmod(D, ratio)

        # A sampler at t sees the value from before t's updates, so a
        # ZeroOrderHold(p) delays by one period p and DiscreteTimeDelay(p, d)
        # by d + 1 (checked exactly in tests/test_proprio_sensor.py). The
        # whole servo periods run at h; only the remainder (< h) needs the
        # plant step. (A hold at an offset inside the period would avoid that,
        # but offset event times are not bit-equal to the plant's step times,
        # so its samples would jitter by a step.)
        b = DiagramBuilder()
        chain = []
        for name, steps, p in (("remainder", r, sample_period), ("delay", m, period)):
            if steps == 1:
                chain.append(b.AddNamedSystem(name, ZeroOrderHold(p, n)))
            elif steps >= 2:
                chain.append(b.AddNamedSystem(name, DiscreteTimeDelay(p, steps - 1, n)))
        if not chain:
            chain.append(b.AddNamedSystem("pass", PassThrough(n)))
        for up, down in zip(chain, chain[1:]):
            b.Connect(up.get_output_port(), down.get_input_port())
        self._chain = chain
        clock = b.AddNamedSystem("clock", tick_clock(period))
        self._clock = clock
        mux = b.AddNamedSystem("stamp_and_q", Multiplexer([1, n]))
        hold = b.AddNamedSystem("reading", ZeroOrderHold(period, 1 + n))
        self._hold = hold
        b.Connect(clock.get_output_port(), mux.get_input_port(0))
        b.Connect(chain[-1].get_output_port(), mux.get_input_port(1))
        b.Connect(mux.get_output_port(), hold.get_input_port())
        b.ExportInput(chain[0].get_input_port(), "q_true")
        b.ExportOutput(hold.get_output_port(), "reading")
        self._finish(b, "proprio_sensor")
        self.initial_q = q0

    def set_initial_q(self, context, q) -> None:
        """Start (this sensor's own ``context``) as if the arm rested at ``q``
        before t = 0. Drake's primitives start at zero, so a diagram that
        contains this sensor must call this on every new or reset context
        (``ClosedLoop.set_initial_state`` does)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,):
            raise ValueError(f"ProprioSensor.set_initial_q: q must have {self.num_joints} entries, got {q!r}")
        for element in self._chain:
            ctx = self.diagram.GetMutableSubsystemContext(element, context)
            if isinstance(element, ZeroOrderHold):
                ctx.SetDiscreteState(q)
            elif isinstance(element, DiscreteTimeDelay):
                size = ctx.get_discrete_state_vector().size()
                ctx.SetDiscreteState(np.tile(q, size // self.num_joints))
        self.diagram.GetMutableSubsystemContext(self._hold, context).SetDiscreteState(np.concatenate([[0.0], q]))
        self.diagram.GetMutableSubsystemContext(self._clock, context).SetDiscreteState([0.0])
