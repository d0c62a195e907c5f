r"""Delay-compensating state estimate: replay the commands sent since the last reading.

The joint reading is ``t_proprio`` old when it is stamped (and arrives one
servo tick after its stamp), while the commands sent since then are known
exactly. So the position at a later instant is the reading carried forward
through the lag model with those commands (paper §4.2)::

    q(t + s) = e^{-s/tau} q(t) + (1 - e^{-s/tau}) y      while the servo holds y,

which is the continuous form of ``q[k+1] = a q[k] + (1 - a) y[k]``,
``a = exp(-h/tau)``, and also covers readings that fall between servo ticks
(``t_proprio`` = 50 ms is 12.5 ticks of 4 ms).

Timing convention (the servo's, see ``ArmPlant`` and ``LagPlant``): the command
the servo samples at tick ``t_m`` is held on ``(t_m, t_{m+1}]``. ``commands``
is the history of sampled commands, oldest first; its last row is the one held
on ``(T - h, T]``, where ``T`` is the instant estimated; row ``-1 - i`` is
held on ``(T - (i+1) h, T - i h]``. The estimate is then the convex combination::

    q(T) = w_meas q(t_meas) + sum_i w_i commands[i]

with ``w_meas = e^{-(T - t_meas)/tau}``. Where the reading is older than the
history, the oldest command is taken to have been held before it (it is the
closest information there is); a reading at or after ``T`` is returned as is.

``t_meas`` is ``stamp - t_proprio``, snapped up to the reading's sampling grid
when ``sample_period`` is given: ``ProprioSensor`` holds the plant sample at
``ceil((stamp - t_proprio) / dt) dt`` (exact for a discrete plant, such as
``LagPlant`` at dt = h); without it the reading is taken to hold the
continuous ``q(stamp - t_proprio)`` (``ArmPlant``, dt = 1 ms, is both).
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.models.servo.lag import decay, rise

_EPS = 1e-9


class LagStateEstimator:
    """Estimate ``q(T)`` from a delayed reading and the commands sent since.

    Args:
        period: servo period h (s).
        tau: the lag model's time constant (s).
        t_proprio: how old a reading is at its stamp (s), >= 0.
        history: number of commands kept (default: enough for ``t_proprio``
            plus two ticks of arrival and look-ahead, plus one).
        sample_period: the reading's sampling grid dt (s), or None (continuous).

    Attributes:
        history: rows of the command history ``estimate`` expects.
    """

    def __init__(self, period: float, tau: float, t_proprio: float, history: int | None = None,
                 sample_period: float | None = None):
        for name, v in (("period", period), ("tau", tau)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"LagStateEstimator: {name} must be a finite number > 0 s, got {v!r}")
        if not (math.isfinite(t_proprio) and t_proprio >= 0):
            raise ValueError(f"LagStateEstimator: t_proprio must be a finite number >= 0 s, got {t_proprio!r}")
        if sample_period is not None and not (math.isfinite(sample_period) and sample_period > 0):
            raise ValueError(f"LagStateEstimator: sample_period must be None or > 0 s, got {sample_period!r}")
        self.period = float(period)
        self.tau = float(tau)
        self.t_proprio = float(t_proprio)
        self.sample_period = None if sample_period is None else float(sample_period)
        need = int(math.ceil(t_proprio / period - _EPS)) + 3
        self.history = need if history is None else int(history)
        if self.history < 1:
            raise ValueError(f"LagStateEstimator: history must be >= 1, got {history!r}")
        self._ages = np.arange(self.history)[::-1] * self.period  # end of each row's hold, before T
        self._key = None
        self._w = None
        self._w_meas = 1.0

    def measurement_time(self, stamp: float) -> float:
        """The instant a reading stamped ``stamp`` describes."""
        t = stamp - self.t_proprio
        if self.sample_period is not None:
            dt = self.sample_period
            t = math.ceil(t / dt - _EPS) * dt
        return t

    def weights(self, elapsed: float) -> tuple[float, np.ndarray]:
        """``(w_meas, w)`` for a reading ``elapsed`` seconds before ``T``;
        ``w`` has one weight per history row (oldest first); all sum to 1."""
        tau, h = self.tau, self.period
        e = max(0.0, float(elapsed))
        # Row -1-i is held on (T - (i+1) h, T - i h]; the part of it after t_meas:
        ages = self._ages
        length = np.clip(e - ages, 0.0, h)
        w = decay(ages, tau) * rise(length, tau)
        w_meas = decay(e, tau)
        older = e - self.history * h
        if older > 0:  # reading older than the history: the oldest command held before too
            w[0] += decay(self.history * h, tau) * rise(older, tau)
        self._key, self._w, self._w_meas = None, w, w_meas
        return w_meas, w

    def estimate(self, t_target: float, stamp: float, q_meas, commands) -> np.ndarray:
        """``q(t_target)`` from the reading ``(stamp, q_meas)`` and ``commands``
        (``(history, n)``, oldest first, the last held on ``(t_target - h, t_target]``)."""
        elapsed = t_target - self.measurement_time(stamp)
        key = int(elapsed * 1e9 + 0.5) if elapsed >= 0 else -1
        if key == self._key:
            w_meas, w = self._w_meas, self._w
        else:
            w_meas, w = self.weights(elapsed)
            self._key = key
        return w.dot(commands) + w_meas * q_meas
