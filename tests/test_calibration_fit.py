"""The phase fit every delay estimator rests on, and the servo-lag model."""

import dataclasses
import math

import numpy as np
import pytest

from rtvla.analysis.calibration.estimate import Estimate, fit_sine, wrap
from rtvla.analysis.calibration.lag_model import tau_from_gain, tau_from_phase
from rtvla.models.servo.lag import lag_gain, lag_phase, ramp_lag


def test_known_delay_on_irregular_noisy_samples():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0.0, 8.0, 900))
    d = 0.1234
    x = 50 + 80 * np.sin(2 * np.pi * 0.5 * (t - d)) + rng.normal(0, 0.3, t.size)
    f = fit_sine(t, x, 0.5)
    assert f.amplitude == pytest.approx(80, abs=0.1) and f.offset == pytest.approx(50, abs=0.05)
    assert abs(f.delay - d) < 4 * f.delay_se
    assert f.delay_se < 1e-4 and f.residual == pytest.approx(0.3, rel=0.15)
    # Epoch-scale stamps lose nothing (the time origin is a whole number of periods).
    g = fit_sine(t + 1.7e9, x, 0.5)
    assert g.delay == pytest.approx(f.delay, abs=1e-6)


def test_sub_frame_accuracy_at_30_fps():
    """Frames every 33.3 ms, a delay that is no multiple of anything: the
    fitted delay is right to a few hundredths of a frame period."""
    fps, d = 30.0, 0.04567
    t = np.arange(0.013, 8.0, 1 / fps)
    rng = np.random.default_rng(2)
    x = 80 * np.sin(2 * np.pi * 0.5 * (t - d)) + rng.normal(0, 0.3, t.size)
    x = np.round(x * 4) / 4  # quarter-pixel quantisation
    f = fit_sine(t, x, 0.5)
    assert abs(f.delay - d) < 0.003 / fps
    assert f.delay_se < 0.01 / fps


def test_harmonics_do_not_bias_the_phase():
    t = np.linspace(0, 6, 700)
    d = 0.2
    ph = 2 * np.pi * 0.5 * (t - d)
    x = np.sin(ph) + 0.2 * np.sin(2 * ph + 1.0) + 0.1 * np.sin(3 * ph)
    assert fit_sine(t, x, 0.5, harmonics=3).delay == pytest.approx(d, abs=1e-9)


def test_frequency_refinement():
    t = np.linspace(0, 10, 1200)
    x = np.sin(2 * np.pi * 0.5003 * t)
    f = fit_sine(t, x, 0.5, fit_frequency=True)
    assert f.frequency == pytest.approx(0.5003, rel=1e-7)


@pytest.mark.parametrize("t,x,message", [
    (np.linspace(0, 4, 10), np.sin(np.linspace(0, 4, 10) * np.pi), "too few samples"),
    (np.linspace(0, 1, 100), np.sin(np.linspace(0, 1, 100) * np.pi), "less than 1 period"),
    (np.r_[np.linspace(0, 4, 50), 3.0, np.linspace(4.1, 6, 50)], np.zeros(101), "not strictly increasing: index 50"),
    (np.linspace(0, 4, 100), np.full(100, 3.0), "no motion"),
    (np.linspace(0, 4, 100), 1e-3 * np.random.default_rng(0).normal(size=100), "no motion"),
])
def test_bad_input_names_the_problem(t, x, message):
    with pytest.raises(ValueError, match=message):
        fit_sine(t, x, 0.5, name="tip")


def test_nans_are_dropped_and_nan_times_rejected():
    t = np.linspace(0, 4, 200)
    x = np.sin(np.pi * (t - 0.1))
    x[::7] = np.nan
    f = fit_sine(t, x, 0.5)
    assert f.n == 200 - len(x[::7]) and f.delay == pytest.approx(0.1, abs=1e-9)
    t2 = t.copy()
    t2[3] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        fit_sine(t2, np.sin(t2), 0.5)


def test_estimate_is_frozen_and_prints_in_ms():
    e = Estimate("t_camera", 0.0551, 1.7e-5, 600, 3e-4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.value = 0.0
    assert "55.100 ms" in str(e) and "standard error" in str(e)
    assert Estimate.uncertainty_kind == "standard error"


def test_wrap():
    assert wrap(2.3, 2.0, -0.5) == pytest.approx(0.3)
    assert wrap(-0.6, 2.0, -0.5) == pytest.approx(1.4)


@pytest.mark.parametrize("tau", [0.02, 0.15, 0.4])
def test_lag_model_inverts(tau):
    w, h = 2 * np.pi * 0.5, 0.004
    assert tau_from_phase(lag_phase(tau, w, h), w, h) == pytest.approx(tau, rel=1e-9)
    assert tau_from_gain(lag_gain(tau, w, h), w, h) == pytest.approx(tau, rel=1e-7)
    # The discrete lag's ramp lag is tau + h/2 to O(h^2 / tau).
    assert ramp_lag(tau, h) == pytest.approx(tau + h / 2, abs=h * h / tau)
    # Its phase at w is that of a continuous lag behind a command held for h
    # (atan(w tau) + w h / 2), up to the aliases the samples see.
    assert lag_phase(tau, w, h) == pytest.approx(math.atan(w * tau) + w * h / 2, abs=3e-4)


def test_lag_model_rejects_impossible_measurements():
    w, h = 2 * np.pi * 0.5, 0.004
    with pytest.raises(ValueError, match="outside what a first-order servo lag"):
        tau_from_phase(-0.1, w, h)
    with pytest.raises(ValueError, match="outside what a first-order servo lag"):
        tau_from_gain(1.2, w, h)
