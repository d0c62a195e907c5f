"""LED strip rig, t_camera from its frames, and t_readout from stamps."""

import numpy as np
import pytest

from rtvla.analysis.calibration.harness import NONE, Imperfections, simulate_led
from rtvla.analysis.calibration.led import decode_times, estimate_t_camera, led_levels
from rtvla.analysis.calibration.readout import estimate_t_readout
from rtvla.systems.rigs.led_strip import LedStrip, LedStripLayout, gray_decode

LAYOUT = LedStripLayout()


def test_ports_and_image_shape():
    strip = LedStrip(LAYOUT)
    assert strip.num_input_ports() == 0
    h, w = LAYOUT.shape
    assert strip.GetOutputPort("image").size() == h * w
    c = strip.CreateDefaultContext()
    c.SetTime(0.01234)
    img = strip.GetOutputPort("image").Eval(c).reshape(LAYOUT.shape)
    np.testing.assert_array_equal(img, LAYOUT.render(0.01234))
    assert img.min() >= 0 and img.max() <= 255
    shifted = LedStrip(LAYOUT, time_offset=lambda t: 0.5)
    c2 = shifted.CreateDefaultContext()
    c2.SetTime(0.01234)
    np.testing.assert_array_equal(shifted.GetOutputPort("image").Eval(c2), LAYOUT.render(0.51234).ravel())


def test_gray_code_counts_ticks_one_led_at_a_time_over_the_wrap():
    t = (np.arange(2 * 2 ** LAYOUT.n_bits) + 0.5) * LAYOUT.bit_period
    bits = LAYOUT.brightness(t)[:, :LAYOUT.n_bits] > 0.5
    np.testing.assert_array_equal(gray_decode(bits), np.arange(t.size) % 2 ** LAYOUT.n_bits)
    changes = np.abs(np.diff(bits.astype(int), axis=0)).sum(axis=1)
    assert np.all(changes == 1)
    assert np.abs(bits[0].astype(int) - bits[-1].astype(int)).sum() == 1  # cyclic


def test_exposure_window_integrates_the_leds():
    lay = LedStripLayout(exposure_time=0.0004)
    # LSB (last code LED) switches on at t = 1 ms: a window centred on it is half lit.
    b = lay.brightness(np.array([0.0008, 0.0010, 0.0011]))[:, lay.n_bits - 1]
    np.testing.assert_allclose(b, [0.0, 0.5, 0.75], atol=1e-12)


def test_decoded_frame_time_is_sub_tick_exact_without_noise():
    t = np.random.default_rng(0).uniform(0, 3.0, 200)
    images = np.round(LAYOUT.render(t)).astype(np.uint8)
    levels, sat = led_levels(images, LAYOUT)
    shown, ok = decode_times(levels, LAYOUT, sat)
    assert ok.all()
    np.testing.assert_allclose(shown, t, atol=1e-5)  # 1 ms ticks; the phase LEDs: 1 % of a tick (uint8)


@pytest.mark.parametrize("vernier", [4, 0])
def test_known_t_camera_from_constructed_frames(vernier):
    """Frames rendered at t_exp (30 fps, 0.3 ms exposure jitter), stamped
    t_exp + t_camera + jitter, pixel noise: the mean is right to far below a
    frame period (33 ms), and below a 1 ms tick even with the code alone."""
    lay = LedStripLayout(vernier=vernier)
    rng = np.random.default_rng(3)
    t_cam = 0.0551234
    t_exp = 0.0123 + np.arange(300) / 30.0
    shown = t_exp + rng.normal(0, 3e-4, t_exp.size)
    images = np.clip(np.round(lay.render(shown) + rng.normal(0, 2.0, (t_exp.size,) + lay.shape)), 0, 255)
    stamps = t_exp + t_cam + rng.normal(0, 3e-4, t_exp.size)
    e = estimate_t_camera(images.astype(np.uint8), stamps, lay)
    assert abs(e.value - t_cam) < max(4 * e.uncertainty, 1e-5)
    assert abs(e.value - t_cam) < (5e-5 if vernier else 2e-4)
    assert e.n == 300 and e.residual > 0


def test_code_only_locked_frame_rate_reports_its_dithering_bias():
    """Without jitter and at a frame period locked to the tick, the middle of
    the tick is biased; the uncertainty says so."""
    lay = LedStripLayout(vernier=0)
    t_exp = np.arange(120) / 30.0
    images = np.round(lay.render(t_exp)).astype(np.uint8)
    e = estimate_t_camera(images, t_exp + 0.04, lay)
    assert abs(e.value - 0.04) <= 2 * e.uncertainty + 1e-9
    assert "bias bound" in e.method


def test_through_the_delayed_camera():
    rec = simulate_led(0.0613, 0.0271, fps=30.0, phase=0.011, duration=4.0, imperfections=Imperfections(), seed=5)
    assert rec.frames.images.dtype == np.uint8 and rec.frames.images.shape[1:] == LAYOUT.shape
    cam = estimate_t_camera(rec.frames.images, rec.frames.stamps, rec.layout)
    ro = estimate_t_readout(rec.frames.stamps, rec.frames.t_available)
    assert abs(cam.value - 0.0613) < 1e-4 and abs(ro.value - 0.0271) < 3e-4
    exact = simulate_led(0.0613, 0.0271, fps=30.0, phase=0.011, duration=1.0, imperfections=NONE)
    assert estimate_t_camera(exact.frames.images, exact.frames.stamps).value == pytest.approx(0.0613, abs=3e-6)
    np.testing.assert_allclose(exact.frames.t_available - exact.frames.stamps, 0.0271, atol=1e-12)


def _frames(n=40, t_cam=0.05):
    t = np.arange(n) / 30.0
    return np.round(LAYOUT.render(t)).astype(np.uint8), t + t_cam


def test_bad_input_is_a_clear_error():
    images, stamps = _frames()
    with pytest.raises(ValueError, match="too few frames: 5"):
        estimate_t_camera(images[:5], stamps[:5])
    s = stamps.copy()
    s[10] = s[8]
    with pytest.raises(ValueError, match="not strictly increasing: index 10"):
        estimate_t_camera(images, s)
    with pytest.raises(ValueError, match="saturated"):
        estimate_t_camera(np.full_like(images, 255), stamps)
    bright = np.clip(images.astype(int) * 2, 0, 255).astype(np.uint8)  # phase LEDs clip
    with pytest.raises(ValueError, match="phase LEDs clip"):
        estimate_t_camera(bright, stamps)
    with pytest.raises(ValueError, match="no contrast"):
        estimate_t_camera(np.full_like(images, 90), stamps)
    with pytest.raises(ValueError, match="40 images for 39 stamps"):
        estimate_t_camera(images, stamps[:-1])
    with pytest.raises(ValueError, match="outside the"):
        estimate_t_camera(images, stamps, boxes=[(0, 4, 0, 500)] * LAYOUT.n_leds)


def test_t_readout_known_answer_and_errors():
    rng = np.random.default_rng(0)
    stamps = np.arange(200) / 30.0
    arrivals = stamps + 0.0331 + rng.normal(0, 5e-4, 200)
    arrivals[17] += 0.2  # a stalled transfer: cut as an outlier
    e = estimate_t_readout(stamps, arrivals)
    assert abs(e.value - 0.0331) < 4 * e.uncertainty and e.n == 199
    with pytest.raises(ValueError, match="before their stamps"):
        estimate_t_readout(stamps, stamps - 0.01)
    with pytest.raises(ValueError, match="too few frames"):
        estimate_t_readout(stamps[:3], arrivals[:3])
    with pytest.raises(ValueError, match="200 stamps but 199"):
        estimate_t_readout(stamps, arrivals[:-1])
    drifting = stamps + 0.03 + 1e-3 * stamps
    assert "drifts" in estimate_t_readout(stamps, drifting).method
