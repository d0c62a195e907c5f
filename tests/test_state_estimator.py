"""LagStateEstimator: replaying the commands sent since a delayed reading through the lag.

Checked exactly against the lag's own recursion, against the continuous lag
between servo ticks, against ``ProprioSensor`` + ``LagPlant`` in a Drake
diagram (its timing conventions), and for the edge cases: readings older than
the history, readings at or after the instant estimated."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from rtvla.models.state_estimator import LagStateEstimator
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor

H, TAU = 0.004, 0.15


def lag_path(q0, commands, a):
    """q[0..K] of q[k+1] = a q[k] + (1-a) y[k]."""
    q = [np.asarray(q0, float)]
    for y in commands:
        q.append(a * q[-1] + (1 - a) * y)
    return np.array(q)


def test_weights_are_a_convex_combination_and_decay_with_age():
    est = LagStateEstimator(H, TAU, 0.05)
    assert est.history == math.ceil(0.05 / H) + 3
    for elapsed in (0.0, 0.001, 0.004, 0.0541, 0.058, 0.2):
        w_meas, w = est.weights(elapsed)
        assert w.shape == (est.history,)
        assert np.all(w >= 0) and w_meas >= 0
        assert w_meas + w.sum() == pytest.approx(1.0, abs=1e-14)
        assert w_meas == pytest.approx(math.exp(-elapsed / TAU), rel=1e-14)
    w_meas, w = est.weights(0.0)
    assert w_meas == 1.0 and not w.any()
    _, w = est.weights(0.05)
    assert np.all(np.diff(w[w > 0]) > 0)  # newer commands weigh more


@pytest.mark.parametrize("delay_ticks", [0, 1, 5, 13])
def test_exact_on_the_servo_grid(delay_ticks):
    # A reading of q[k - D] plus the D commands since reproduces q[k] exactly.
    rng = np.random.default_rng(delay_ticks)
    a = math.exp(-H / TAU)
    y = rng.normal(size=(40, 3))
    q = lag_path(rng.normal(size=3), y, a)
    est = LagStateEstimator(H, TAU, t_proprio=delay_ticks * H, sample_period=H)
    L = est.history
    for k in range(L + 1, 41):
        t_target = k * H
        stamp = t_target  # reading of q(t_target - t_proprio)
        hist = y[k - L:k]  # the last row is held on (t_{k-1}, t_k]
        q_est = est.estimate(t_target, stamp, q[k - delay_ticks], hist)
        np.testing.assert_allclose(q_est, q[k], rtol=0, atol=1e-13)


def test_exact_between_ticks_for_the_continuous_lag():
    # t_proprio = 12.5 ticks: the reading falls mid-hold; the continuous lag
    # q(t + s) = e^{-s/tau} q(t) + (1 - e^{-s/tau}) y is replayed exactly.
    rng = np.random.default_rng(7)
    y = rng.normal(size=(60, 2))
    fine = 8  # sub-steps per servo tick
    a_f = math.exp(-H / fine / TAU)
    q = [rng.normal(size=2)]
    for k in range(60):
        for _ in range(fine):
            q.append(a_f * q[-1] + (1 - a_f) * y[k])
    q = np.array(q)  # q at t = i * H / fine
    est = LagStateEstimator(H, TAU, t_proprio=12.5 * H)
    L = est.history
    for k in range(L + 2, 60):
        t_target = k * H
        stamp = (k - 2) * H  # as LagMpc sees it: stamped one tick before now, now is t_target - h
        t_meas = stamp - 12.5 * H
        q_meas = q[int(round(t_meas / H * fine))]
        q_est = est.estimate(t_target, stamp, q_meas, y[k - L:k])
        np.testing.assert_allclose(q_est, q[k * fine], rtol=0, atol=1e-13)


def test_a_reading_older_than_the_history_uses_the_oldest_command():
    est = LagStateEstimator(H, TAU, t_proprio=0.0, history=3)
    y = np.full((3, 1), 0.7)
    # Constant commands: exact whatever the age, since the oldest one held before too.
    q_est = est.estimate(1.0, 1.0 - 0.1, np.array([0.2]), y)
    expect = 0.7 + (0.2 - 0.7) * math.exp(-0.1 / TAU)
    assert q_est[0] == pytest.approx(expect, abs=1e-14)


def test_a_reading_at_or_after_the_target_is_returned_as_is():
    est = LagStateEstimator(H, TAU, t_proprio=0.0)
    y = np.ones((est.history, 2))
    q = np.array([0.3, -0.4])
    np.testing.assert_array_equal(est.estimate(1.0, 1.0, q, y), q)
    np.testing.assert_array_equal(est.estimate(1.0, 1.5, q, y), q)


def test_matches_proprio_sensor_and_lag_plant_in_a_diagram():
    # The real timing conventions: LagPlant's sampling and ProprioSensor's
    # stamps, t_proprio = 50 ms (12.5 ticks, snapped to the sample grid).
    n, t_proprio = 2, 0.05
    rng = np.random.default_rng(3)
    times = np.arange(0, 0.6 + 1e-9, H)
    values = rng.normal(size=(n, times.size))
    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values)))
    plant = add_lag_plant(b, n, TAU, H)
    sensor = add_proprio_sensor(b, n, H, H, t_proprio)
    b.Connect(src.get_output_port(), plant.command)
    b.Connect(plant.q, sensor.q_true)
    logs = [LogVectorOutput(port, b, H) for port in (src.get_output_port(), plant.q, sensor.reading)]
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.6)
    ctx = sim.get_context()
    cmd, q, reading = (log.FindLog(ctx).data().T for log in logs)  # row k: what a sampler sees at t_k
    est = LagStateEstimator(H, TAU, t_proprio, sample_period=H)
    L = est.history
    for k in range(L + 2, times.size - 1):
        # An update at t_k sees the reading stamped t_{k-1} and estimates q(t_{k+1});
        # the servo holds on (t_m, t_{m+1}] the command it sampled at t_m.
        hist = cmd[k - L + 1:k + 1]
        q_est = est.estimate(times[k + 1], reading[k, 0], reading[k, 1:], hist)
        np.testing.assert_allclose(q_est, q[k + 1], rtol=0, atol=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="tau"):
        LagStateEstimator(H, 0.0, 0.05)
    with pytest.raises(ValueError, match="t_proprio"):
        LagStateEstimator(H, TAU, -1.0)
    with pytest.raises(ValueError, match="sample_period"):
        LagStateEstimator(H, TAU, 0.05, sample_period=0.0)
