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

On the rig's screen (held bars, a 4 ms staircase) the same 6 % holds with the
staircase modelled (``held_bars``, ``staircase.py``); at N = 2,000 the ratios
are 1.008, 0.983, 1.007, 1.007 (``se_check``). Both ways of getting it wrong
fail it: the staircase counted as noise gives 2.3-2.5, and the model without
the held bars' dependence on the time bar's edges (the ``c_edge`` term) 1.2
(over 400 films).
"""

from rtvla.analysis.calibration.se_check import se_versus_scatter


def test_the_reported_standard_errors_match_the_scatter_of_the_estimates():
    for name, (scatter, se, _) in se_versus_scatter(1000, staircase=False).items():
        assert abs(se / scatter - 1) <= 0.06, (name, se, scatter)


def test_on_the_screens_staircase_the_standard_errors_match_the_scatter_too():
    for name, (scatter, se, bias) in se_versus_scatter(1000, staircase=True).items():
        assert abs(se / scatter - 1) <= 0.06, (name, se, scatter)
        # Unbiased: the mean of 1,000 estimates is within 3 of its standard errors.
        assert abs(bias) <= 3 * scatter / 1000 ** 0.5, (name, bias, scatter)
