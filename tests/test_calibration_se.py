"""The sway estimator's standard errors against Monte-Carlo scatter.

Seeded synthetic films of the four tracks (camera start phase, stamp jitter
and marker noise drawn per dataset), each estimated once: the mean reported
standard error must match the standard deviation of the estimates.

Why 1,000 datasets and 6 %: the scatter's own relative standard error is
``1 / sqrt(2 (N - 1))`` = 2.2 % at N = 1,000, so 6 % is 2.7 of them, and the
seeds are fixed (no flakiness). The former standard errors -- each track's
own fit, combined as if independent -- were off by -10 % (screen latency:
the stamp jitter's error is larger where the track is steep, which a constant
noise level misses), +8 % (t_proprio) and +17 % (t_motion; the tracks share
each frame's stamp jitter): each fails this test. At N = 2,000 the present
ones are within 1.5 % (1.008, 0.986, 1.001).
"""

import math

import numpy as np

from rtvla.analysis.calibration.estimate import Estimate
from rtvla.analysis.calibration.sway import estimate_sway
from rtvla.models.servo.lag import lag_phase

H, F = 0.004, 0.5
W = 2 * math.pi * F


def _film(seed, staircase, t_cam=0.0211, L=0.0373, t_p=0.0437, tau=0.1433, n=900, fps=119.88):
    """The four tracks (px) and the stamps: a random camera start, 0.3 ms
    stamp jitter shared by the tracks of a frame, 0.05 px marker noise.
    ``staircase``: the command and reported bars are held for h (the rig's
    screen); else they are shown smooth, h/2 late (what the estimator's hold
    correction assumes on average)."""
    rng = np.random.default_rng(seed)
    t_exp = rng.uniform(0.0, 1.0) + np.arange(n) / fps
    stamps = t_exp + t_cam + rng.normal(0.0, 3e-4, n)
    d_tip = lag_phase(tau, W, H) / W
    ts = t_exp - L
    hold = (lambda t: np.floor(t / H) * H) if staircase else (lambda t: t - H / 2)
    u = {"time": np.sin(W * ts), "command": np.sin(W * hold(ts)),
         "reported": np.sin(W * (hold(ts) - t_p - d_tip)), "tip": np.sin(W * (t_exp - d_tip))}
    return stamps, {k: 100 + 80 * v + rng.normal(0.0, 0.05, n) for k, v in u.items()}


def _scatter_and_se(n_sets, staircase):
    names = ("screen_latency", "t_proprio", "t_motion", "tau")
    values, ses = {k: [] for k in names}, {k: [] for k in names}
    for seed in range(n_sets):
        stamps, tracks = _film(seed, staircase)
        e = estimate_sway(stamps, tracks, F, H, Estimate("t_camera", 0.0211, 0.0, 600))
        for k in names:
            values[k].append(getattr(e, k).value)
            ses[k].append(getattr(e, k).uncertainty)
    return {k: (float(np.std(values[k], ddof=1)), float(np.mean(ses[k]))) for k in names}


def test_the_reported_standard_errors_match_the_scatter_of_the_estimates():
    for name, (scatter, se) in _scatter_and_se(1000, staircase=False).items():
        assert abs(se / scatter - 1) <= 0.06, (name, se, scatter)


def test_with_the_screens_staircase_the_standard_errors_stay_conservative():
    # The held bars' staircase leaves a residual that the fits count as noise,
    # but the frames sample its phases evenly, so it averages out far faster
    # than noise: the errors of t_proprio / t_motion / tau are about 2.4 times
    # their scatter (the screen latency's, from the unheld time bar, is exact).
    got = _scatter_and_se(300, staircase=True)
    assert abs(got["screen_latency"][1] / got["screen_latency"][0] - 1) <= 0.12
    for name in ("t_proprio", "t_motion", "tau"):
        scatter, se = got[name]
        assert se >= scatter, (name, se, scatter)
