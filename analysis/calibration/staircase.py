"""The screen's held bars, modelled: the staircase's deterministic part of a track.

The command and reported bars are held: the command sent at the servo tick
``k h`` (system clock) is shown from ``k h + L`` for one period ``h``, so a
frame exposed at ``e`` sees the value sent at ``floor((e - L) / h) h``. The
sway's fit (``fit_sine``) treats the bar as smooth and ``h / 2`` late; what it
leaves, the difference between the staircase and that smooth curve, is a
sawtooth of the frame's *step phase* ``frac((e - L) / h)``: deterministic,
not noise. Counted as noise it overstates the standard errors (about 2.4x on
the rig's 4 ms screen: the frames sample the step phases evenly, so it
averages out much faster than noise), and it adds a little to the scatter.

``held_part`` gives that deterministic part per frame from the fitted curve,
with the step edges placed by the time bar (in stamp time they are at ``k h +
L + t_camera = k h + D_time + phi0 / w``, which needs no ``t_camera``) and the
exposures on the camera's regular clock (``exposure_clock``: stamp jitter is
a host-side error; the exposures themselves are regular). The sway
(``estimate_sway``) subtracts it, leaves out the frames whose step is
ambiguous (within ``EDGE_SIGMAS`` standard errors of an edge: a frame put on
the wrong step has an error of a whole step), and refits. The refitted
delay then depends on where the edges were put -- it follows the time bar's
delay by ``c_edge = -influence . d_edge`` (close to 1: the steps' middles move
with the edges), so in t_motion and t_proprio, which subtract the time bar's
delay, its error mostly cancels -- and on the clock (a line through the
stamps), both of which the sway carries into its standard errors.
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.analysis.calibration.estimate import SineFit

# Edge margin in standard errors of the edges' position.
EDGE_SIGMAS = 3.0


def exposure_clock(stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """``(clock, slots)``: the frames' stamps on a regular clock, a line
    through the stamps against the frame's slot (dropped frames keep theirs).

    Why: a camera exposes on its own regular clock; the stamps add host-side
    jitter, which would put frames near a step edge on the wrong step. If the
    stamps do not sit on one regular clock (a slot cannot be assigned to each
    frame within a quarter period), they are taken as the exposure times
    (``slots`` None)."""
    s = np.asarray(stamps, dtype=float)
    gaps = np.diff(s)
    # Slots from the gaps (each a whole number of periods), not from the
    # elapsed time: a rate error of the median gap would add up over the film.
    steps = np.round(gaps / float(np.median(gaps)))
    if np.any(steps < 1):
        return s, None
    k = np.concatenate([[0.0], np.cumsum(steps)])
    slope, icpt = np.polyfit(k, s - s[0], 1)
    line = s[0] + icpt + slope * k
    if float(np.max(np.abs(s - line))) > slope / 4:
        return s, None
    return line, k


def through_clock(v: np.ndarray, slots: np.ndarray | None) -> np.ndarray:
    """``P^T v``, ``P`` the clock's linear dependence on the stamps
    (``d clock / d stamps``: the projection on the line; the identity if the
    stamps are the clock)."""
    if slots is None:
        return v
    a = np.column_stack([np.ones_like(slots), slots])
    return a @ np.linalg.lstsq(a, v, rcond=None)[0]


def _series(fit: SineFit, t: np.ndarray, t_ref: float, derivative: bool = False) -> np.ndarray:
    """The fitted offset and harmonics at times ``t`` (``fit_sine``'s design,
    no drift: coefficients offset, then sin / cos of each harmonic), or their
    time derivative."""
    w = 2 * math.pi * fit.frequency
    c = fit.coefficients
    tr = t - t_ref
    out = np.zeros_like(tr) if derivative else np.full_like(tr, c[0])
    for h in range(1, (len(c) - 1) // 2 + 1):
        a, b = c[2 * h - 1], c[2 * h]
        if derivative:
            out += h * w * (a * np.cos(h * w * tr) - b * np.sin(h * w * tr))
        else:
            out += a * np.sin(h * w * tr) + b * np.cos(h * w * tr)
    return out


def held_part(fit: SineFit, stamps: np.ndarray, clock: np.ndarray, edge: float, edge_se: float,
              hold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(part, ambiguous, d_edge, d_clock)`` over the fit's samples (``fit.sample_index``).

    Args:
        fit: the held bar's ``fit_sine`` (smooth model, no drift) against ``stamps``.
        stamps: (N,) the frames' stamps (s) the fit was given.
        clock: (N,) the same frames on the camera's clock (``exposure_clock``).
        edge: stamp time (s) of one step edge; the edges are ``edge + k hold``.
        edge_se: standard error of ``edge`` (s).
        hold: how long each value is shown (s).

    ``part``: the staircase minus the fitted smooth curve (units of the
    track); ``ambiguous``: frames within ``EDGE_SIGMAS * edge_se`` of an edge;
    ``d_edge``, ``d_clock``: ``part``'s derivatives by ``edge`` and by the
    frame's own ``clock`` (track units per s), to propagate their errors."""
    idx = fit.sample_index
    s = clock[idx]
    # The time origin fit_sine used (a whole number of periods near its first sample).
    t_ref = round(float(stamps[idx[0]]) * fit.frequency) / fit.frequency
    phase = np.mod((s - edge) / hold, 1.0)
    # The smooth curve is the staircase's values h/2 late: a frame on a step
    # sees the curve at the step's middle.
    step_mid = s - phase * hold + hold / 2
    part = _series(fit, step_mid, t_ref) - _series(fit, s, t_ref)
    margin = EDGE_SIGMAS * edge_se / hold
    # The step's middle moves with the edge, not with the frame's time.
    d_edge = _series(fit, step_mid, t_ref, derivative=True)
    d_clock = -_series(fit, s, t_ref, derivative=True)
    return part, (phase < margin) | (phase > 1 - margin), d_edge, d_clock
