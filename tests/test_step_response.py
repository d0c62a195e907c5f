"""fit_first_order: recovers tau and dead time from noisy synthetic responses;
rejects malformed input with a ValueError naming the argument."""

from __future__ import annotations

import numpy as np
import pytest

from rtvla.analysis.step_response import FirstOrderFit, fit_first_order


def _response(t, t0, y0, y1, tau, dead):
    return np.where(t < t0 + dead, y0, y1 + (y0 - y1) * np.exp(-(t - t0 - dead) / tau))


def test_exact_data_is_recovered_exactly():
    t = np.arange(0.0, 1.5, 0.001)
    y = _response(t, 0.2, 1.0, 3.0, 0.15, 0.012)
    fit = fit_first_order(t, y, 0.2, 1.0, 3.0)
    assert isinstance(fit, FirstOrderFit)
    assert fit.tau == pytest.approx(0.15, rel=1e-9)
    assert fit.dead_time == pytest.approx(0.012, abs=1e-9)
    assert fit.rms_residual < 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    "tau, dead, y0, y1",
    [(0.15, 0.0, 0.0, 0.05), (0.15, 0.007, 1.2, 1.25), (0.05, 0.02, 0.0, -1.0), (0.4, 0.03, -0.3, 0.2)],
)
def test_noisy_data(seed, tau, dead, y0, y1):
    rng = np.random.default_rng(seed)
    t0 = 0.1
    t = np.arange(0.0, t0 + 8 * tau, 0.001)
    step = abs(y1 - y0)
    noise = 0.01 * step
    y = _response(t, t0, y0, y1, tau, dead) + noise * rng.standard_normal(t.size)
    fit = fit_first_order(t, y, t0, y0, y1)
    assert fit.tau == pytest.approx(tau, rel=0.02)
    assert fit.dead_time == pytest.approx(dead, abs=max(0.002, 0.02 * tau))
    assert fit.rms_residual == pytest.approx(noise, rel=0.1)


def test_irregular_sampling_and_samples_before_t0():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 2.0, 800))
    y = _response(t, 0.5, 0.0, 1.0, 0.2, 0.01)
    fit = fit_first_order(t, y, 0.5, 0.0, 1.0)
    assert fit.tau == pytest.approx(0.2, rel=1e-6)
    assert fit.dead_time == pytest.approx(0.01, abs=1e-4)


def test_lists_are_accepted():
    t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    y = list(_response(np.array(t), 0.0, 0.0, 1.0, 0.2, 0.0))
    assert fit_first_order(t, y, 0.0, 0.0, 1.0).tau == pytest.approx(0.2, rel=1e-6)


T = np.linspace(0.0, 1.0, 101)
Y = _response(T, 0.1, 0.0, 1.0, 0.15, 0.0)


@pytest.mark.parametrize(
    "t, y, t0, y0, y1, word",
    [
        (T, Y[:-1], 0.1, 0.0, 1.0, r"\by\b.*same length"),
        (T.reshape(1, -1), Y, 0.1, 0.0, 1.0, r"\bt\b.*1-D"),
        (T, Y.reshape(-1, 1), 0.1, 0.0, 1.0, r"\by\b.*1-D"),
        (T[::-1], Y, 0.1, 0.0, 1.0, r"\bt\b.*monotonic"),
        (np.where(T == T[5], np.nan, T), Y, 0.1, 0.0, 1.0, r"\bt\b.*finite"),
        (T, np.where(T == T[50], np.inf, Y), 0.1, 0.0, 1.0, r"\by\b.*finite"),
        (T, Y, float("nan"), 0.0, 1.0, r"\bt0\b"),
        (T, Y, 0.1, "zero", 1.0, r"\by0\b"),
        (T, Y, 0.1, 0.0, float("inf"), r"\by1\b"),
        (T, Y, 0.1, 0.5, 0.5, r"\by1\b.*differ"),
        (T, Y, 0.975, 0.0, 1.0, r"\bt\b.*at least 5 samples"),
        (T, Y, 2.0, 0.0, 1.0, r"\bt\b.*at least 5 samples"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(t, y, t0, y0, y1, word):
    with pytest.raises(ValueError, match=word):
        fit_first_order(t, y, t0, y0, y1)
