"""Servo lag and t_proprio from a joint log of the sway (no camera).

A log of the sway (``readers.read_joint_log``) holds the commands with the
times they were sent and the readings with their stamps. Both are samples,
so a sinusoid fitted to each (``fit_sine``, irregular sampling is fine)
gives their phases directly, with no hold correction:

- ``D_cmd``: the commands' delay behind ``sin(w t)`` (0 for ``sin(w t_k)``);
- ``D_rep = D_cmd + t_motion + t_proprio``: a reading stamped t holds the
  position at ``t - t_proprio``, which lags the command by ``t_motion``.

So the log gives the total ``t_motion + t_proprio`` exactly, but not the
split: the camera's view of the tip (``sway.estimate_sway``) separates them.
Without a camera, the split uses the lag *model*: the amplitude ratio
``|reported| / |commanded| = |H(w)|`` of the first-order lag gives tau,
hence ``t_motion = psi(tau) / w`` and ``t_proprio`` = total - t_motion. This
holds for a servo that is a first-order lag (LagPlant exactly; ArmPlant and
real arms to the extent their gain at ``w`` is that of one); it is reported as
such. If ``t_proprio`` is known (e.g. from the film), tau comes from the
phase instead, which does not depend on the gain.

Sub-frame / sub-sample: the phase of a sinusoid fitted to N samples is far
finer than the sampling period (see ``estimate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

from rtvla.analysis.calibration.estimate import Estimate, combine_se, fit_sine, wrap
from rtvla.analysis.calibration.lag_model import propagate, tau_from_gain, tau_from_phase
from rtvla.analysis.calibration.readers import JointLog
from rtvla.models.servo.lag import lag_phase, ramp_lag

MIN_SAMPLES = 50


@dataclass(frozen=True)
class LogLagEstimate:
    """Result of ``estimate_lag_from_log``.

    Attributes:
        total: ``t_motion + t_proprio`` (s), from the phases alone.
        t_motion, t_proprio, tau: ``Estimate``s (s).
        gain: amplitude ratio reported / commanded at the sway frequency.
        split: how the total was split: ``"gain"`` (first-order model) or
            ``"given t_proprio"``.
        ramp_lag: ``h / (1 - exp(-h/tau))`` (s).
    """

    total: Estimate
    t_motion: Estimate
    t_proprio: Estimate
    tau: Estimate
    gain: float
    gain_se: float
    split: str
    ramp_lag: float
    fits: dict = field(repr=False)


def estimate_lag_from_log(log: JointLog, frequency: float, servo_period: float,
                          t_proprio: Union[Estimate, float, None] = None, harmonics: int = 3,
                          min_samples: int = MIN_SAMPLES) -> LogLagEstimate:
    """tau, t_motion and t_proprio from a sway log (module docstring).

    Args:
        log: commands and readings of the swaying joint.
        frequency: the sway frequency (Hz).
        servo_period: h (s), the lag model's step.
        t_proprio: if known (an ``Estimate`` or s), split the total with it
            and get tau from the phase; otherwise split by the gain.
    """
    if not (math.isfinite(servo_period) and servo_period > 0):
        raise ValueError(f"joint log: servo_period must be a finite number > 0 s, got {servo_period!r}")
    kw = dict(harmonics=harmonics, min_samples=min_samples)
    fc = fit_sine(log.t_commanded, log.commanded, frequency, name="joint log: commanded", **kw)
    fr = fit_sine(log.t_reported, log.reported, frequency, name="joint log: reported", **kw)
    w = 2 * math.pi * frequency
    T = 1.0 / frequency
    total = float(wrap(fr.delay - fc.delay, T, -T / 4))
    total_se = combine_se(fr.delay_se, fc.delay_se)
    n = min(fc.n, fr.n)
    res = max(fc.residual, fr.residual)
    gain = fr.amplitude / fc.amplitude
    gain_se = gain * math.hypot(fr.amplitude_se / fr.amplitude, fc.amplitude_se / fc.amplitude)
    h = servo_period
    mk = lambda name, v, s, how: Estimate(name, v, s, n, res, "rad", how)  # noqa: E731
    if t_proprio is None:
        tau = tau_from_gain(gain, w, h, "joint log: reported/commanded")
        tau_se = propagate(lambda g: tau_from_gain(g, w, h), gain, gain_se)
        tm = lag_phase(tau, w, h) / w
        tm_se = propagate(lambda x: lag_phase(x, w, h) / w, tau, tau_se)
        tp, tp_se = total - tm, combine_se(total_se, tm_se)
        split = "gain"
        how = "split by the gain of a first-order lag"
    else:
        p = t_proprio if isinstance(t_proprio, Estimate) else Estimate("t_proprio", float(t_proprio), 0.0, 0)
        tp, tp_se = p.value, p.uncertainty
        tm, tm_se = total - tp, combine_se(total_se, tp_se)
        tau = tau_from_phase(w * tm, w, h, "joint log: reported behind commanded")
        tau_se = propagate(lambda x: tau_from_phase(w * x, w, h), tm, tm_se)
        split = "given t_proprio"
        how = "total minus the given t_proprio"
    return LogLagEstimate(
        total=mk("t_motion+t_proprio", total, total_se, f"reported behind commanded at {frequency:g} Hz"),
        t_motion=mk("t_motion", tm, tm_se, how),
        t_proprio=mk("t_proprio", tp, tp_se, how),
        tau=mk("tau", tau, tau_se, how),
        gain=gain, gain_se=gain_se, split=split, ramp_lag=ramp_lag(tau, h), fits={"commanded": fc, "reported": fr})
