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

Built from Drake's C++ primitives (delay lines, and one affine system that
stamps and holds the reading), mostly at the servo period, so a reading costs
no Python callback -- at a 1 ms plant step a Python history buffer cost more
than the arm itself. Every element is a leaf the simulator visits on every
step (plus its events), so there are as
few as the delay allows: at most a delay line for the remainder of
``t_proprio`` below one servo period (on the coarsest grid of plant steps
whose event times are exactly the plant's, e.g. 2 ms for 2 steps of 1 ms: its
events are the only ones between ticks), a servo-period delay line, and the
stamp-and-hold. (Folding the servo-period delay line into the stamp-and-hold
as a shift register saves that leaf, but its dense 80 x 80 update cost more
than the leaf; docs/results/stage_costs.md.)

Ports:

- input  ``q_true`` (n, rad): the plant's true joint position.
- output ``reading`` (1 + n): ``[stamp (s), q (rad) ...]``; no direct feedthrough.

Args:
    num_joints: n.
    sample_period: the plant's discrete step dt (s); the history's resolution.
    period: the servo period h (s); an integer multiple of ``sample_period``.
    t_proprio: reading delay (s), >= 0.
    initial_q: the rest pose before t = 0 (rad).
    name: prefix of the leaves' names (``"<name>/<element>"``).

``add_proprio_sensor`` adds the leaves to the caller's ``DiagramBuilder`` and
returns ``SensorPorts``.
"""

from __future__ import annotations

import math

import numpy as np
from dataclasses import dataclass
from typing import Callable

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import AffineSystem, DiscreteTimeDelay, ZeroOrderHold

from rtvla.models.arguments import positive_finite, whole_number

_EPS = 1e-9  # tolerance on floating-point times, far below any physical step


def _power_of_two(k: int) -> bool:
    return k >= 1 and k & (k - 1) == 0


def integer_ratio(num: float, den: float, what: str) -> int:
    """``num / den`` as an int, or a ValueError saying ``what`` is not a multiple."""
    r = num / den
    k = int(round(r))
    if k < 1 or abs(r - k) > 1e-6:
        raise ValueError(f"{what}: {num!r} s is not a positive integer multiple of {den!r} s")
    return k


def stamp_and_hold(num_joints: int, period: float) -> AffineSystem:
    """A C++ sample-and-hold at the servo period that also stamps the sample:
    state ``[k, c, q_h]`` with ``k <- k + 1`` (a tick counter), ``c <- k`` and
    ``q_h <- u``; output ``[period * c, q_h]``. Updated at the tick ``t_k =
    k h`` it outputs ``[k h, u(t_k)]`` from just after ``t_k``, i.e. it is a
    ``ZeroOrderHold`` of ``[clock, u]``; the stamp ``period * k`` is exactly
    the floating-point value of Drake's own event time for that tick (an
    integer times the period), and every other entry of the matrices is 0 or
    1, so the held positions are the sampled ones bit for bit. One leaf and
    one event where a clock, a multiplexer and a hold were three."""
    n = int(num_joints)
    A = np.zeros((2 + n, 2 + n))
    A[0, 0] = 1.0  # k <- k + 1 (with f0)
    A[1, 0] = 1.0  # c <- k
    B = np.zeros((2 + n, n))
    B[2:, :] = np.eye(n)  # q_h <- u
    f0 = np.zeros(2 + n)
    f0[0] = 1.0
    C = np.zeros((1 + n, 2 + n))
    C[0, 1] = period
    C[1:, 2:] = np.eye(n)
    return AffineSystem(A=A, B=B, f0=f0, C=C, D=np.zeros((1 + n, n)), y0=np.zeros(1 + n), time_period=period)


@dataclass(frozen=True)
class SensorPorts:
    """Ports of the proprio sensor built into the caller's builder.

    Attributes:
        q_true: input (n, rad); reading: output (1 + n), ``[stamp, q...]``.
        set_initial_q: ``(root_context, q)``: start as if the arm rested at
            ``q`` before t = 0. Drake's primitives start at zero, so a diagram
            that contains this sensor must call it on every new or reset
            context (``ClosedLoop.set_initial_state`` does).
        delay_steps: plant steps between the true position and the reading.
        remainder_period: the step of the delay line for the remainder below
            one servo period (s).
        leaves: the sensor's leaves, upstream first.
    """

    q_true: InputPort
    reading: OutputPort
    set_initial_q: Callable[[object, np.ndarray], None]
    delay_steps: int
    remainder_period: float
    leaves: tuple


def _remainder_grid(r: int, ratio: int, sample_period: float, period: float) -> int:
    """Plant steps per sample of the remainder's delay line (see below)."""
    # The remainder runs on the coarsest grid that holds t_k - r dt for
    # every tick t_k: p plant steps with p = gcd(r, ratio), r / p samples
    # (e.g. r = 2 of 4 -> one hold at 2 ms, two events per tick instead of
    # four; each event costs ~1.5 us). Its event times must be bit-equal to
    # the plant's and the ticks', or a sample would land a step off (see
    # add_proprio_sensor): with p and ratio / p powers of two (and h exactly
    # ratio / p times the grid), Drake's event times k p dt and k h are the
    # plant's own step times exactly, since scaling by a power of two is
    # exact in floating point; otherwise the remainder stays on the plant step.
    every = math.gcd(r, ratio) if r else 1
    if not (_power_of_two(every) and _power_of_two(ratio // every)
            and (ratio // every) * (every * sample_period) == period):
        every = 1
    return every


def add_proprio_sensor(builder: DiagramBuilder, num_joints: int, sample_period: float, period: float,
                       t_proprio: float, initial_q=None, name: str = "proprio") -> SensorPorts:
    """Add the sensor's leaves to ``builder``; see the module docstring."""
    if not (math.isfinite(t_proprio) and t_proprio >= 0):
        raise ValueError(f"ProprioSensor: t_proprio must be a finite delay >= 0 s, got {t_proprio!r}")
    if not (math.isfinite(sample_period) and sample_period > 0):
        raise ValueError(f"ProprioSensor: sample_period must be > 0 s, got {sample_period!r}")
    n = whole_number(num_joints, "ProprioSensor: num_joints", 1)
    positive_finite(period, "ProprioSensor: period")
    ratio = integer_ratio(period, sample_period, "ProprioSensor: period")
    q0 = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float)
    if q0.shape != (n,):
        raise ValueError(f"ProprioSensor: initial_q must have {n} entries, got {initial_q!r}")
    # Plant steps between the true position and the reading, split into
    # whole servo periods m and a remainder of r plant steps.
    D = int(math.floor(t_proprio / sample_period + _EPS))
    m, r = divmod(D, ratio)
    every = _remainder_grid(r, ratio, sample_period, period)
    remainder_period = every * sample_period

    # A sampler at t sees the value from before t's updates, so a
    # ZeroOrderHold(p) delays by one period p and DiscreteTimeDelay(p, d)
    # by d + 1 (checked exactly in tests/test_proprio_sensor.py). The
    # whole servo periods run at h; only the remainder (< h) needs a finer
    # grid. (A hold at an offset inside the period would avoid that,
    # but offset event times are not bit-equal to the plant's step times,
    # so its samples would jitter by a step; a sample strictly between
    # two plant steps would be exact but costs a simulator step per tick.)
    chain = []
    for element, steps, p in (("remainder", r // every, remainder_period), ("delay", m, period)):
        if steps == 1:
            chain.append(builder.AddNamedSystem(f"{name}/{element}", ZeroOrderHold(p, n)))
        elif steps >= 2:
            chain.append(builder.AddNamedSystem(f"{name}/{element}", DiscreteTimeDelay(p, steps - 1, n)))
    for up, down in zip(chain, chain[1:]):
        builder.Connect(up.get_output_port(), down.get_input_port())
    # The stamp-and-hold samples the delayed position at every tick: the
    # reading stamped t_k, on the output from just after t_k.
    hold = builder.AddNamedSystem(f"{name}/reading", stamp_and_hold(n, period))
    if chain:
        builder.Connect(chain[-1].get_output_port(), hold.get_input_port())

    def set_initial_q(root_context, q) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (n,):
            raise ValueError(f"ProprioSensor.set_initial_q: q must have {n} entries, got {q!r}")
        for element in chain:
            ctx = element.GetMyMutableContextFromRoot(root_context)
            if isinstance(element, ZeroOrderHold):
                ctx.SetDiscreteState(q)
            elif isinstance(element, DiscreteTimeDelay):
                size = ctx.get_discrete_state_vector().size()
                ctx.SetDiscreteState(np.tile(q, size // n))
        # Tick counter 0, stamp 0, holding q: the reading before the first tick.
        hold.GetMyMutableContextFromRoot(root_context).SetDiscreteState(np.concatenate([[0.0, 0.0], q]))

    return SensorPorts(q_true=(chain[0] if chain else hold).get_input_port(), reading=hold.get_output_port(),
                       set_initial_q=set_initial_q, delay_steps=D, remainder_period=remainder_period,
                       leaves=tuple(chain) + (hold,))
