"""The held bars' staircase model (``analysis/calibration/staircase.py``)."""

import math

import numpy as np
import pytest

from rtvla.analysis.calibration.estimate import fit_sine
from rtvla.analysis.calibration.se_check import F, H, TRUTH, synthetic_sway
from rtvla.analysis.calibration.staircase import EDGE_SIGMAS, exposure_clock, held_part, through_clock
from rtvla.analysis.calibration.sway import estimate_sway

FPS = 119.88


def test_the_camera_clock_is_recovered_through_stamp_jitter_and_dropped_frames():
    rng = np.random.default_rng(4)
    slots = np.arange(1200.0)
    keep = rng.uniform(size=slots.size) > 0.02
    keep[0] = True
    exposure = 12.3456 + slots[keep] / FPS
    stamps = exposure + rng.normal(0, 3e-4, exposure.size)
    clock, k = exposure_clock(stamps)
    assert np.array_equal(k, slots[keep])
    assert np.max(np.abs(clock - exposure)) < 3e-5  # ten times better than a stamp
    # The clock's dependence on the stamps is the projection on the line.
    v = rng.normal(size=stamps.size)
    eps = 1e-7
    assert np.allclose(through_clock(v, k) @ np.ones(stamps.size) * eps,
                       v @ (exposure_clock(stamps + eps)[0] - clock), rtol=1e-5)


def test_stamps_on_no_regular_clock_are_taken_as_the_exposures():
    stamps = np.cumsum(np.random.default_rng(1).uniform(0.004, 0.012, 300))
    clock, k = exposure_clock(stamps)
    assert k is None and np.array_equal(clock, stamps)
    v = np.arange(300.0)
    assert np.array_equal(through_clock(v, None), v)


def test_the_staircase_part_is_what_separates_the_held_bar_from_the_smooth_curve():
    w = 2 * math.pi * F
    t = 0.37 + np.arange(900) / FPS  # exposures, on the stamps' clock here
    edge = 0.0584  # the screen's step edges: edge + k h
    held = np.floor((t - edge) / H) * H + edge  # each frame sees the value sent at its step's start
    x = 100 + 80 * np.sin(w * held)
    fit = fit_sine(t, x, F)
    part, ambiguous, d_edge, d_clock = held_part(fit, t, t, edge, 1e-5, H)
    # What is left is the smooth curve h/2 late, the fit's own fundamental.
    smooth = 100 + 80 * np.sin(w * (t - H / 2))
    assert np.max(np.abs(x - part - smooth)[~ambiguous]) < 0.02  # px, of a 0.5 px staircase
    assert np.max(np.abs(x - smooth)) > 0.4
    frac = np.mod((t - edge) / H, 1.0)
    near = np.minimum(frac, 1 - frac) < EDGE_SIGMAS * 1e-5 / H
    assert np.array_equal(ambiguous, near) and 0 < ambiguous.sum() < 40
    # The derivatives: moving the edges moves the steps' middles with them.
    step = 1e-6
    part2 = held_part(fit, t, t, edge + step, 1e-5, H)[0]
    assert np.allclose(((part2 - part) / step)[~ambiguous], d_edge[~ambiguous], rtol=1e-3, atol=1.0)
    part3 = held_part(fit, t, t + step, edge, 1e-5, H)[0]
    assert np.allclose(((part3 - part) / step)[~ambiguous], d_clock[~ambiguous], rtol=1e-3, atol=1.0)


def test_a_camera_locked_to_the_servo_is_measured_with_the_staircase_modelled():
    """At 125 fps (8 ms = 2 servo periods) every frame sees its step at the
    same phase, so the staircase does not average out: as smooth bars t_motion
    is off by up to h/2 (1.7 ms here) while reporting ~20 us; modelled, it is
    within 3 of its standard errors."""
    cam = TRUTH["t_camera"]
    stamps, tracks = synthetic_sway(0, True, fps=125.0)
    raw = estimate_sway(stamps, tracks, F, H, cam, held_bars=False)
    assert abs(raw.t_motion.value - TRUTH["t_motion"]) > 1e-3 > 30 * raw.t_motion.uncertainty
    e = estimate_sway(stamps, tracks, F, H, cam)
    for k in ("t_motion", "t_proprio", "tau"):
        est = getattr(e, k)
        assert abs(est.value - TRUTH[k]) < 3 * est.uncertainty, (k, est, TRUTH[k])
    # When the frames sit on the step edges, which step they show is unknown: an error, not a guess.
    stamps, tracks = synthetic_sway(62, True, fps=125.0)
    with pytest.raises(ValueError, match="track 'command': 900 of 900 frames are exposed within .* step edge"):
        estimate_sway(stamps, tracks, F, H, cam)
