"""The sway estimator's standard errors against Monte-Carlo scatter.

Seeded synthetic films of the four tracks (``se_check.synthetic_sway``:
camera start phase, stamp jitter and marker noise drawn per film), each
estimated once: the mean reported standard error must match the standard
deviation of the estimates.

Why 1,000 datasets and 6 %: the scatter's own relative standard error is
``1 / sqrt(2 (N - 1))`` = 2.2 % at N = 1,000, so 6 % is 2.7 of them, and the
seeds are fixed (no flakiness). The former standard errors -- each track's
own fit, combined as if independent -- were off by -10 % (screen latency:
the stamp jitter's error is larger where the track is steep, which a constant
noise level misses), +8 % (t_proprio) and +17 % (t_motion; the tracks share
each frame's stamp jitter): each fails this test. At N = 2,000 the present
ones are within 1.5 % (1.008, 0.986, 1.001).
"""

from rtvla.analysis.calibration.se_check import se_versus_scatter


def test_the_reported_standard_errors_match_the_scatter_of_the_estimates():
    for name, (scatter, se) in se_versus_scatter(1000, staircase=False).items():
        assert abs(se / scatter - 1) <= 0.06, (name, se, scatter)


def test_with_the_screens_staircase_the_standard_errors_stay_conservative():
    # The held bars' staircase leaves a residual that the fits count as noise,
    # but the frames sample its phases evenly, so it averages out far faster
    # than noise: the errors of t_proprio / t_motion / tau are about 2.4 times
    # their scatter (the screen latency's, from the unheld time bar, is exact).
    got = se_versus_scatter(300, staircase=True)
    assert abs(got["screen_latency"][1] / got["screen_latency"][0] - 1) <= 0.12
    for name in ("t_proprio", "t_motion", "tau"):
        scatter, se = got[name]
        assert se >= scatter, (name, se, scatter)
