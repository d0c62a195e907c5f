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
a host-side error; the exposures themselves are regular). The sway subtracts
it and refits, and leaves out of the noise estimate the frames whose step is
ambiguous (within a margin of an edge, from the edges' own standard error):
a frame put on the wrong step there has a residual of a whole step, which is
an error of the model's edge, not noise that scatters the estimate.
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.analysis.calibration.estimate import SineFit

# Edge margin in standard errors of the edges' position.
EDGE_SIGMAS = 3.0


def exposure_clock(stamps: np.ndarray) -> np.ndarray:
    """The frames' stamps on a regular clock: a line through the stamps
    against the frame index (dropped frames keep their slot).

    Why: a camera exposes on its own regular clock; the stamps add host-side
    jitter, which would put frames near a step edge on the wrong step. If the
    stamps do not sit on one regular clock (a slot cannot be assigned to each
    frame within a quarter period), they are taken as the exposure times."""
    s = np.asarray(stamps, dtype=float)
    gaps = np.diff(s)
    # Slots from the gaps (each a whole number of periods), not from the
    # elapsed time: a rate error of the median gap would add up over the film.
    steps = np.round(gaps / float(np.median(gaps)))
    if np.any(steps < 1):
        return s
    k = np.concatenate([[0.0], np.cumsum(steps)])
    slope, icpt = np.polyfit(k, s - s[0], 1)
    line = s[0] + icpt + slope * k
    if float(np.max(np.abs(s - line))) > slope / 4:
        return s
    return line


def _series(fit: SineFit, t: np.ndarray, t_ref: float) -> np.ndarray:
    """The fitted offset and harmonics at times ``t`` (``fit_sine``'s design,
    no drift: coefficients offset, then sin / cos of each harmonic)."""
    w = 2 * math.pi * fit.frequency
    c = fit.coefficients
    tr = t - t_ref
    out = np.full_like(tr, c[0])
    for h in range(1, (len(c) - 1) // 2 + 1):
        out += c[2 * h - 1] * np.sin(h * w * tr) + c[2 * h] * np.cos(h * w * tr)
    return out


def held_part(fit: SineFit, stamps: np.ndarray, clock: np.ndarray, edge: float, edge_se: float,
              hold: float) -> tuple[np.ndarray, np.ndarray]:
    """``(part, ambiguous)`` over the fit's samples (``fit.sample_index``).

    Args:
        fit: the held bar's ``fit_sine`` (smooth model, no drift) against ``stamps``.
        stamps: (N,) the frames' stamps (s) the fit was given.
        clock: (N,) the same frames on the camera's clock (``exposure_clock``).
        edge: stamp time (s) of one step edge; the edges are ``edge + k hold``.
        edge_se: standard error of ``edge`` (s).
        hold: how long each value is shown (s).

    ``part``: the staircase minus the fitted smooth curve (units of the
    track); ``ambiguous``: frames within ``EDGE_SIGMAS * edge_se`` of an edge."""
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
    return part, (phase < margin) | (phase > 1 - margin)
