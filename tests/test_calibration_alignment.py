"""The history-buffer lookup that pairs a frame with the joint reading of its exposure."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from rtvla.models.joint_history import JointHistory, aligned_reading, exposure_time, interpolate_reading
from rtvla.systems.sensing.delayed_camera import DelayedCamera
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor
from rtvla.systems.rigs.sampled_sine import SampledSine


def test_interpolates_between_stamps_and_handles_the_ends():
    s = np.array([0.0, 0.004, 0.008, 0.012])
    q = np.column_stack([s * 10, -s])
    np.testing.assert_allclose(interpolate_reading(s, q, 0.005), [0.05, -0.005])
    np.testing.assert_allclose(interpolate_reading(s, q, 0.012), [0.12, -0.012])
    np.testing.assert_allclose(interpolate_reading(s, q, 0.0), [0.0, 0.0])
    with pytest.raises(ValueError, match="3.000 ms after the newest reading"):
        interpolate_reading(s, q, 0.015)
    with pytest.raises(ValueError, match="before the oldest"):
        interpolate_reading(s, q, -0.001)
    np.testing.assert_allclose(interpolate_reading(s, q, 0.015, "hold"), q[-1])
    np.testing.assert_allclose(interpolate_reading(s, q, 0.016, "extrapolate"), [0.16, -0.016])
    np.testing.assert_allclose(interpolate_reading(s, q, -0.004, "extrapolate"), [-0.04, 0.004])
    with pytest.raises(ValueError, match=r"not increasing at index 2 \(0.004 after 0.004\)"):
        interpolate_reading([0.0, 0.004, 0.004], q[:3], 0.001)
    with pytest.raises(ValueError, match="no readings"):
        interpolate_reading([], np.zeros((0, 2)), 0.0)
    with pytest.raises(ValueError, match="beyond must be one of"):
        interpolate_reading(s, q, 0.001, "nearest")


def test_exposure_time_from_stamp_or_arrival():
    assert exposure_time(t_camera=0.055, frame_stamp=1.0) == pytest.approx(0.945)
    assert exposure_time(t_camera=0.055, t_available=1.0, t_readout=0.033) == pytest.approx(0.912)
    with pytest.raises(ValueError, match="exactly one"):
        exposure_time(t_camera=0.055, frame_stamp=1.0, t_available=1.1)
    with pytest.raises(ValueError, match="t_readout is needed"):
        exposure_time(t_camera=0.055, t_available=1.0)
    s = np.arange(0, 1.0, 0.004)
    # the reading stamped t_exp + t_proprio
    assert aligned_reading(s, s, t_camera=0.055, t_proprio=0.05, frame_stamp=0.8) == pytest.approx(0.795)


def test_ring_buffer():
    hist = JointHistory(2, capacity=4)
    for k in range(7):
        hist.push(0.004 * k, [k, -k])
    hist.push(0.024, [99, 99])  # the same reading seen twice: ignored
    s, q = hist.arrays()
    np.testing.assert_allclose(s, [0.012, 0.016, 0.02, 0.024])
    np.testing.assert_allclose(hist.at_stamp(0.018), [4.5, -4.5])
    with pytest.raises(ValueError, match="older than the newest"):
        hist.push(0.01, [0, 0])
    with pytest.raises(ValueError, match="before the oldest"):
        hist.at_stamp(0.005)
    with pytest.raises(ValueError, match="2 joint values"):
        hist.push(0.03, [1.0])


def test_aligned_reading_is_the_position_at_the_exposure():
    """Arm (LagPlant, 0.1 ms step) swaying; ProprioSensor 50 ms late; camera 55 +
    33 ms late. At each frame's arrival, the history lookup returns the true
    position at the exposure to interpolation accuracy; the newest reading is
    t_camera + t_readout - t_proprio + motion off."""
    h, dt, tp, tc, tr = 0.004, 1e-4, 0.05, 0.055, 0.033
    b = DiagramBuilder()
    src = b.AddSystem(SampledSine([0.0], [0.3], 1.0, h))
    plant = add_lag_plant(b, 1, 0.15, dt)
    sensor = add_proprio_sensor(b, 1, dt, h, tp)
    cam = b.AddSystem(DelayedCamera(1, 30.0, tc, tr, 0.0123))
    b.Connect(src.get_output_port(), plant.command)
    b.Connect(plant.q, sensor.q_true)
    b.Connect(plant.q, cam.GetInputPort("world"))
    log = b.AddSystem(VectorLogSink(2, h))
    b.Connect(sensor.reading, log.get_input_port())
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    hist = JointHistory(1, capacity=64)
    cam_ctx = cam.GetMyContextFromRoot(ctx)
    aligned, newest, truth = [], [], []
    seen = set()
    t = 0.0
    while t < 3.0:
        t = round(t + h, 9)
        sim.AdvanceTo(t)
        r = sensor.reading.Eval(sensor.reading.get_system().GetMyContextFromRoot(ctx))
        hist.push(r[0], r[1:])
        f = cam.GetOutputPort("frame").Eval(cam_ctx)
        if f is not None and f.index not in seen and t > 1.0:
            seen.add(f.index)
            aligned.append(hist.aligned(t_camera=tc, t_proprio=tp, frame_stamp=f.stamp)[0])
            newest.append(hist.arrays()[1][-1, 0])
            truth.append(f.content[0])  # the camera's snapshot of q at t_exp
    aligned, newest, truth = map(np.array, (aligned, newest, truth))
    assert len(truth) > 50
    # The readings are 4 ms apart and the plant moves in 0.1 ms steps at up to
    # 1.6 rad/s: one step is 1.6e-4 rad.
    assert np.max(np.abs(aligned - truth)) < 2.5e-4
    assert np.max(np.abs(newest - truth)) > 0.01  # what the uncompensated pairing gets wrong
    assert math.isfinite(float(np.mean(aligned)))
