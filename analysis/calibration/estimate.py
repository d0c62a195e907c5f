"""What every estimator returns, and the phase fit they share.

``Estimate``: one identified quantity with its uncertainty. The uncertainty is
always a *standard error* (one sigma of the estimate, from the scatter of the
data it was computed from, propagated through the formula), never a
half-width.

``fit_sine``: least squares of ``x(t) = c + sum_h [a_h sin(h w t) + b_h cos(h w t)]``
(+ optionally a linear drift) at a known angular frequency ``w`` (optionally
refined by Gauss-Newton), on *irregular* sample times. The phase of the
fundamental is what the delay estimators use. Why it is sub-frame accurate:
every sample constrains the phase, whatever the sample instants, so the
standard error of the delay is ``~ sigma_x / (A w sqrt(N / 2))`` -- with a
marker noise ``sigma_x`` of a tenth of a pixel on an 80 px swing at 0.5 Hz
and 1000 frames this is a few microseconds, far below the frame period
(8.3 ms at 120 fps). Frame jitter enters as noise on ``t`` (an error of
``A w dt`` on ``x``), averaged the same way. The harmonics absorb a
non-sinusoidal trace (a staircase, a non-linear pixel mapping); being
orthogonal to the fundamental over whole periods they do not bias its phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """One identified quantity.

    Attributes:
        name: what it is (``t_camera``, ``tau``, ...).
        value: the estimate (s).
        uncertainty: its standard error (s), one sigma.
        n: number of samples (frames, log rows, ...) it was computed from.
        residual: RMS residual of the underlying fit, in ``residual_unit``
            (frames: s; pixel tracks: px; logs: rad).
        residual_unit: unit of ``residual``.
        method: one line on how it was obtained.
    """

    name: str
    value: float
    uncertainty: float
    n: int
    residual: float = float("nan")
    residual_unit: str = "s"
    method: str = ""

    uncertainty_kind = "standard error"

    def __str__(self) -> str:
        return (f"{self.name} = {self.value * 1e3:.3f} ms +- {self.uncertainty * 1e3:.3f} ms (standard error, "
                f"n = {self.n})")


@dataclass(frozen=True)
class SineFit:
    """A fitted sinusoid ``x = offset + amplitude sin(w t + phase) + ...``.

    Attributes:
        name: the signal.
        frequency: f (Hz) used (refined if asked).
        amplitude, phase, offset: of the fundamental (phase in rad, (-pi, pi],
            referred to t = 0 -- exactly: to a whole number of periods of the
            given frequency near the first sample).
        delay: ``-phase / w`` wrapped to [-T/4, 3T/4) (T = 1/f): the signal is
            ``sin(w (t - delay))``, so a signal that lags ``sin(w t)`` by d has delay d.
        amplitude_se, phase_se, delay_se, frequency_se: standard errors.
        residual: RMS residual (units of x).
        n: samples used.
        span: time covered (s).
        sample_index: (n,) which of the given samples were used (the finite ones).
        delay_influence: (n,) the delay's linearised dependence on each used
            sample (s per unit of x): its error is ``delay_influence @ errors``.
        residuals: (n,) the fit's residuals, scaled by ``sqrt(n / dof)`` (unbiased
            in mean square); ``delay_combination_se`` uses both.
    """

    name: str
    frequency: float
    amplitude: float
    phase: float
    offset: float
    delay: float
    amplitude_se: float
    phase_se: float
    delay_se: float
    frequency_se: float
    residual: float
    n: int
    span: float
    coefficients: np.ndarray = field(repr=False, default=None)
    sample_index: np.ndarray = field(repr=False, default=None)
    delay_influence: np.ndarray = field(repr=False, default=None)
    residuals: np.ndarray = field(repr=False, default=None)

    @property
    def omega(self) -> float:
        return 2 * math.pi * self.frequency

    @property
    def period(self) -> float:
        return 1.0 / self.frequency


def wrap(x, period: float, low: float):
    """``x`` modulo ``period``, into ``[low, low + period)``."""
    return low + np.mod(np.asarray(x, dtype=float) - low, period)


def check_times(t, what: str = "time", strict: bool = True) -> np.ndarray:
    """``t`` as a finite, increasing 1-D float array, or a ValueError naming the first bad entry."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D array of times, got shape {t.shape}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"{what}: {bad.size} times are not finite numbers (first at index {bad[0]}: {float(t[bad[0]])!r})")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0 if strict else d < 0)
    if bad.size:
        i = bad[0] + 1
        raise ValueError(f"{what}: times are not {'strictly ' if strict else ''}increasing: index {i} "
                         f"(t = {float(t[i])!r}) follows index {i - 1} (t = {float(t[i - 1])!r}); "
                         f"{bad.size} such place(s)")
    return t


def _usable_samples(t, x, frequency, name, min_samples, min_periods):
    """(t, x, span) of the finite samples; a ValueError naming the problem."""
    if not (math.isfinite(frequency) and frequency > 0):
        raise ValueError(f"{name}: frequency must be a finite number > 0 Hz, got {frequency!r}")
    t = check_times(t, f"{name}: time")
    x = np.asarray(x, dtype=float)
    if x.shape != t.shape:
        raise ValueError(f"{name}: {x.size} samples for {t.size} times")
    ok = np.isfinite(x)
    t, x, index = t[ok], x[ok], np.flatnonzero(ok)
    if t.size < min_samples:
        raise ValueError(f"{name}: too few samples: {t.size} usable, need at least {min_samples}")
    span = float(t[-1] - t[0])
    if span * frequency < min_periods:
        raise ValueError(f"{name}: samples span {span:.3f} s, less than {min_periods:g} period(s) of the "
                         f"{frequency:g} Hz sway ({min_periods / frequency:.3f} s)")
    return t, x, span, index


def _sine_design(tr, freq, harmonics, drift, span):
    """Design matrix: offset [, drift], then sin and cos of each harmonic."""
    w = 2 * math.pi * freq
    cols = [np.ones_like(tr)]
    if drift:
        cols.append((tr - tr.mean()) / max(span, 1e-12))
    for h in range(1, harmonics + 1):
        cols += [np.sin(h * w * tr), np.cos(h * w * tr)]
    return np.column_stack(cols)


def _sine_design_d_freq(tr, coef, freq, harmonics, k0):
    """d/df of the model (all harmonics) at the coefficients ``coef``."""
    w = 2 * math.pi * freq
    dcol = np.zeros_like(tr)
    for h in range(1, harmonics + 1):
        a, b = coef[k0 + 2 * (h - 1)], coef[k0 + 2 * (h - 1) + 1]
        dcol += 2 * math.pi * h * tr * (a * np.cos(h * w * tr) - b * np.sin(h * w * tr))
    return dcol


def _linear_maps(design, s2):
    """``(pinv, cov)``: the least-squares coefficients' linear dependence on
    the samples (``coef = pinv @ x``) and their covariance at noise variance ``s2``."""
    normal = design.T @ design
    return np.linalg.solve(normal, design.T), s2 * np.linalg.inv(normal)


def fit_sine(t, x, frequency: float, *, name: str = "signal", harmonics: int = 3, drift: bool = False,
             fit_frequency: bool = False, min_periods: float = 1.0, min_samples: int = 20,
             min_snr: float = 10.0, max_residual: float = 0.5) -> SineFit:
    """Fit a sinusoid of known frequency to samples ``x`` at times ``t``.

    Args:
        t: sample times (s), strictly increasing (irregular is fine).
        x: samples, same length; NaNs are dropped (a marker not found).
        frequency: f (Hz), > 0.
        name: names the signal in errors.
        harmonics: number of harmonics fitted (1 = the fundamental only).
        drift: also fit a linear drift of the offset.
        fit_frequency: refine f by Gauss-Newton (e.g. a camera clock that runs
            at a slightly different rate).
        min_periods: the samples must span at least this many periods.
        min_samples: at least this many finite samples.
        min_snr: the fundamental's amplitude must exceed this many standard
            errors, else "no motion".

    Raises:
        ValueError naming the problem: too few samples, too short, non-monotonic
        time, no motion.
    """
    t, x, span, index = _usable_samples(t, x, frequency, name, min_samples, min_periods)
    f = float(frequency)
    # Time origin: a whole number of (given) periods near the first sample, so
    # that the phase referred to it is the phase referred to t = 0 and the
    # design matrix stays well conditioned even for epoch time stamps.
    t_ref = round(float(t[0]) * f) / f
    tr = t - t_ref

    k0 = 2 if drift else 1  # index of the fundamental's sin coefficient
    f_se = 0.0
    for _ in range(8 if fit_frequency else 1):
        A = _sine_design(tr, f, harmonics, drift, span)
        coef, *_ = np.linalg.lstsq(A, x, rcond=None)
        if not fit_frequency:
            break
        J = np.column_stack([A, _sine_design_d_freq(tr, coef, f, harmonics, k0)])
        r = x - A @ coef
        step, *_ = np.linalg.lstsq(J, r, rcond=None)
        f += step[-1]
        if abs(step[-1]) < 1e-12 * f:
            break
    A = _sine_design(tr, f, harmonics, drift, span)
    if np.linalg.matrix_rank(A) < A.shape[1]:
        raise ValueError(f"{name}: the sample times cannot resolve a {f:g} Hz sinusoid (they alias onto it); "
                         f"are the times in the right unit?")
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    r = x - A @ coef
    dof = max(t.size - A.shape[1] - (1 if fit_frequency else 0), 1)
    s2 = float(r @ r) / dof
    design = np.column_stack([A, _sine_design_d_freq(tr, coef, f, harmonics, k0)]) if fit_frequency else A
    pinv, cov = _linear_maps(design, s2)
    if fit_frequency:
        f_se = math.sqrt(max(cov[-1, -1], 0.0))
        cov = cov[:-1, :-1]
    a, b = coef[k0], coef[k0 + 1]
    amp = math.hypot(a, b)
    var_a, var_b, cab = cov[k0, k0], cov[k0 + 1, k0 + 1], cov[k0, k0 + 1]
    amp_se = math.sqrt(max((a * a * var_a + b * b * var_b + 2 * a * b * cab) / max(amp * amp, 1e-300), 0.0))
    if not (amp > min_snr * amp_se and amp > 1e-12 * (1 + float(np.max(np.abs(x))))):
        raise ValueError(f"{name}: no motion at {f:g} Hz: fitted amplitude {amp:.3g} is not above {min_snr:g} "
                         f"standard errors ({amp_se:.3g}); is the signal moving, and is the frequency right?")
    rms = math.sqrt(float(r @ r) / t.size)
    if rms > max_residual * amp:
        raise ValueError(f"{name}: does not look like a {f:g} Hz sinusoid: the fit leaves an RMS residual of "
                         f"{rms:.3g}, {rms / amp:.2f} of its amplitude {amp:.3g}; is it the sway, at this frequency?")
    w = 2 * math.pi * f
    phase = math.atan2(b, a)  # x ~ amp sin(w (t - t_ref) + phase); t_ref is a whole number of periods
    phase_se = math.sqrt(max((b * b * var_a + a * a * var_b - 2 * a * b * cab) / amp ** 4, 0.0))
    delay = float(wrap(-phase / w, 1.0 / f, -0.25 / f))
    delay_se = phase_se / w
    # d delay / d(a, b) = (b, -a) / (amp^2 w): the delay's influence of each sample.
    influence = (b * pinv[k0] - a * pinv[k0 + 1]) / (amp * amp * w)
    return SineFit(name=name, frequency=f, amplitude=amp, phase=phase, offset=float(coef[0]), delay=delay,
                   amplitude_se=amp_se, phase_se=phase_se, delay_se=delay_se, frequency_se=f_se,
                   residual=rms, n=int(t.size), span=span, coefficients=coef, sample_index=index,
                   delay_influence=influence, residuals=r * math.sqrt(t.size / dof))


def combine_se(*terms: float) -> float:
    """Root-sum-square of independent standard errors."""
    return math.sqrt(sum(float(s) ** 2 for s in terms))


def delay_combination_se(fits: list[tuple[float, SineFit]], num_samples: int, *independent: float,
                         residuals: dict | None = None, extra: np.ndarray | None = None) -> float:
    """Standard error of ``sum(sign * fit.delay)`` over fits of the *same*
    samples (tracks of one film, all against the same frame stamps), combined
    with ``independent`` standard errors.

    Why not ``combine_se`` of the fits' ``delay_se``: an error common to the
    tracks of a frame -- the frame's stamp jitter, which shifts every track
    alike -- cancels in a difference of delays and adds up in a sum, which
    treating the fits as independent misses (a difference of two tracks then
    reports up to sqrt(2) times its scatter). Here the error of the
    combination is linearised sample by sample, ``sum_i (sum_k sign_k g_ki r_ki)^2``
    (the sandwich, or heteroscedasticity-consistent, variance over frames,
    which are independent of each other); for one fit it is its ``delay_se``
    to within the scatter of the residuals. ``num_samples``: how many samples
    (frames) the fits were given; ``residuals``: residuals to use instead of a
    fit's own, by fit name (a fit's residuals with a known deterministic part removed);
    ``extra``: (num_samples,) further linearised errors of the combination per
    sample, added to each sample's term (an error that reaches it another way)."""
    total = np.zeros(int(num_samples))
    residuals = residuals or {}
    for sign, fit in fits:
        total[fit.sample_index] += sign * fit.delay_influence * residuals.get(fit.name, fit.residuals)
    if extra is not None:
        total += extra
    return combine_se(math.sqrt(float(total @ total)), *independent)
