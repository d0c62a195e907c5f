"""The sway rig (command, screen, tip) and t_proprio / tau / screen latency from its film."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from rtvla.analysis.calibration.estimate import Estimate
from rtvla.analysis.calibration.harness import NONE, Imperfections, SwayConfig, simulate_sway
from rtvla.analysis.calibration.led import estimate_t_camera
from rtvla.analysis.calibration.harness import simulate_led
from rtvla.models.servo.lag import lag_phase
from rtvla.analysis.calibration.sway import TrackLine, estimate_sway, extract_tracks, tracks_from_layout
from rtvla.systems.rigs.sampled_sine import SampledSine
from rtvla.systems.rigs.sway_rig import TRACKS, SwayRig, SwayRigLayout

H = 0.004
F = 0.5
W = 2 * math.pi * F


def test_sampled_sine_holds_each_tick():
    s = SampledSine([0.1, 0.0], [0.0, 0.3], F, H, phase=0.2)
    assert s.num_input_ports() == 0 and s.GetOutputPort("command").size() == 2
    c = s.CreateDefaultContext()
    for t in (0.0, 0.004, 0.0041, 0.00799999, 1.234):
        c.SetTime(t)
        tk = math.floor(t / H + 1e-7) * H
        np.testing.assert_allclose(s.GetOutputPort("command").Eval(c), [0.1, 0.3 * math.sin(W * tk + 0.2)],
                                   atol=1e-15)
    # 3 * 0.004 in floating point is 0.012000000000000002: still tick 3.
    c.SetTime(3 * 0.004)
    assert s.GetOutputPort("command").Eval(c)[1] == pytest.approx(0.3 * math.sin(W * 0.012 + 0.2))
    with pytest.raises(ValueError, match="frequency"):
        SampledSine([0.0], [0.1], 0.0, H)


def test_rig_ports_and_feedthrough():
    rig = SwayRig(2, 1, H, F, 0.03, 0.0, 0.3)
    assert [rig.get_input_port(i).get_name() for i in range(rig.num_input_ports())] == ["command", "reading",
                                                                                         "q_true"]
    lay = SwayRigLayout()
    assert rig.GetOutputPort("image").size() == int(np.prod(lay.shape)) and lay.shape[2] == 3
    img = rig.GetOutputPort("image").get_index()
    assert rig.HasDirectFeedthrough(rig.GetInputPort("q_true").get_index(), img)
    assert not rig.HasDirectFeedthrough(rig.GetInputPort("command").get_index(), img)
    assert not rig.HasDirectFeedthrough(rig.GetInputPort("reading").get_index(), img)
    with pytest.raises(ValueError, match="display_latency"):
        SwayRig(1, 0, H, F, -0.01, 0.0, 0.3)
    with pytest.raises(ValueError, match="joint"):
        SwayRig(1, 3, H, F, 0.01, 0.0, 0.3)


def test_screen_shows_what_was_sent_display_latency_ago_exactly():
    L = 0.0317
    b = DiagramBuilder()
    cmd = b.AddSystem(SampledSine([0.0], [0.3], F, H))
    # A "reading" whose value is its own stamp would need a sensor; a constant
    # reading stamped 0.0 checks the lookup by stamp (shown once t - L >= 0).
    reading = b.AddSystem(ConstantVectorSource([0.0, 0.15]))
    tip = b.AddSystem(ConstantVectorSource([0.06]))
    rig = b.AddSystem(SwayRig(1, 0, H, F, L, 0.0, 0.3))
    b.Connect(cmd.get_output_port(), rig.GetInputPort("command"))
    b.Connect(reading.get_output_port(), rig.GetInputPort("reading"))
    b.Connect(tip.get_output_port(), rig.GetInputPort("q_true"))
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    rc = rig.GetMyContextFromRoot(ctx)
    for t in (0.01, 0.0317, 0.05, 0.1233, 0.5, 1.2345):
        sim.AdvanceTo(t)
        u = rig.displayed(rc)
        assert u[0] == pytest.approx(math.sin(W * (t - L)), abs=1e-12)
        expected_cmd = cmd.value(np.array([t - L]))[0, 0] if t - L >= 0 else 0.0
        assert u[1] * 0.3 == pytest.approx(expected_cmd, abs=1e-12)
        assert u[2] * 0.3 == pytest.approx(0.15 if t - L >= 0 else 0.0, abs=1e-12)
        assert u[3] * 0.3 == pytest.approx(0.06, abs=1e-12)


def test_markers_are_found_to_a_fraction_of_a_pixel():
    lay = SwayRigLayout()
    u = np.random.default_rng(0).uniform(-1, 1, (200, 4))
    images = np.stack([np.round(lay.render(x)).astype(np.uint8) for x in u])
    tr = extract_tracks(images, tracks_from_layout(lay))
    for i, name in enumerate(TRACKS):
        np.testing.assert_allclose(tr[name], lay.center_px + lay.amplitude_px * u[:, i], atol=0.05)


def _constructed(t_cam=0.0211, L=0.0373, t_p=0.0437, tau=0.1433, n=900, fps=119.88, noise=0.05, seed=0):
    """Tracks built from the formulas (staircases for the held bars), stamps jittered."""
    rng = np.random.default_rng(seed)
    t_exp = 0.0037 + np.arange(n) / fps
    stamps = t_exp + t_cam + rng.normal(0, 3e-4, n)
    d_tip = lag_phase(tau, W, H) / W
    ts = t_exp - L  # what the screen shows was sent then
    hold = lambda t: np.floor(t / H) * H  # noqa: E731
    u = {"time": np.sin(W * ts), "command": np.sin(W * hold(ts)),
         "reported": np.sin(W * (hold(ts) - t_p - d_tip)), "tip": np.sin(W * (t_exp - d_tip))}
    return stamps, {k: 100 + 80 * v + rng.normal(0, noise, n) for k, v in u.items()}, d_tip


def test_known_delays_from_constructed_tracks():
    stamps, tracks, d_tip = _constructed()
    e = estimate_sway(stamps, tracks, F, H, Estimate("t_camera", 0.0211, 2e-5, 600))
    assert e.screen_latency.value == pytest.approx(0.0373, abs=1e-4)
    assert e.t_proprio.value == pytest.approx(0.0437, abs=1e-4)
    assert e.t_motion.value == pytest.approx(d_tip, abs=1e-4)
    assert e.tau.value == pytest.approx(0.1433, abs=1.5e-4)
    for est in (e.screen_latency, e.t_proprio, e.t_motion, e.tau):
        assert 0 < est.uncertainty < 1e-4 and est.n == 900
    assert e.ramp_lag == pytest.approx(e.tau.value + H / 2, abs=1e-4)


def test_sub_frame_at_30_fps():
    """120 frames at 30 fps (33 ms apart) over 4 s: every delay within 1 ms."""
    stamps, tracks, d_tip = _constructed(n=120, fps=29.97, noise=0.2, seed=1)
    e = estimate_sway(stamps, tracks, F, H, 0.0211)
    assert abs(e.t_proprio.value - 0.0437) < 1e-3 / 3 and abs(e.tau.value - 0.1433) < 1e-3 / 2
    assert abs(e.screen_latency.value - 0.0373) < 1e-3 / 3


def test_film_of_the_lag_plant():
    cfg = SwayConfig(plant="lag", tau=0.1217, t_proprio=0.0383, t_camera=0.0264, display_latency=0.0458,
                     camera_phase=0.0021, duration=4.0, plant_step=2.5e-4)
    rec = simulate_sway(cfg, Imperfections(), seed=2)
    assert rec.frames.images.dtype == np.uint8 and rec.frames.images.shape[1:] == SwayRigLayout().shape
    led = simulate_led(cfg.t_camera, 0.005, fps=cfg.fps, phase=cfg.camera_phase, duration=2.0, seed=3)
    cam = estimate_t_camera(led.frames.images, led.frames.stamps)
    e = estimate_sway(rec.frames.stamps, extract_tracks(rec.frames.images), F, H, cam)
    assert abs(e.screen_latency.value - 0.0458) < 2e-4
    assert abs(e.t_proprio.value - 0.0383) < 3e-4  # the sensor realises it to its 0.25 ms step
    assert abs(e.tau.value - 0.1217) < 4e-4
    # The host's log of the same sway: the total is exact, the gain split close.
    from rtvla.analysis.calibration.lag_log import estimate_lag_from_log

    lg = estimate_lag_from_log(rec.log, F, H)
    assert lg.total.value == pytest.approx(lag_phase(0.1217, W, H) / W + rec.truth["t_proprio_realised"], abs=2e-5)
    assert abs(lg.tau.value - 0.1217) < 1e-4 and lg.split == "gain"
    assert estimate_lag_from_log(rec.log, F, H, t_proprio=0.0383).tau.value == pytest.approx(0.1217, abs=3e-4)


def test_bad_input_names_what_is_wrong():
    stamps, tracks, _ = _constructed(n=300)
    with pytest.raises(ValueError, match="too few frames: 20"):
        estimate_sway(stamps[:20], {k: v[:20] for k, v in tracks.items()}, F, H, 0.0211)
    with pytest.raises(ValueError, match=r"tracks \['tip'\] are missing"):
        estimate_sway(stamps, {k: v for k, v in tracks.items() if k != "tip"}, F, H, 0.0211)
    still = dict(tracks, tip=np.full(300, 100.0) + np.random.default_rng(0).normal(0, 0.05, 300))
    with pytest.raises(ValueError, match="track 'tip': no motion"):
        estimate_sway(stamps, still, F, H, 0.0211)
    s = stamps.copy()
    s[100] = s[99] - 1e-3
    with pytest.raises(ValueError, match="not strictly increasing: index 100"):
        estimate_sway(s, tracks, F, H, 0.0211)
    with pytest.raises(ValueError, match="screen latency comes out negative"):
        estimate_sway(stamps, tracks, F, H, 0.09)  # the t_camera of another camera
    lay = SwayRigLayout()
    images = np.stack([np.round(lay.render([0.1 * i % 1, 0, 0, 0])).astype(np.uint8) for i in range(50)])
    sat = images.copy()
    row = tracks_from_layout(lay)["reported"].row
    sat[:, row, :, :] = np.clip(sat[:, row, :, :].astype(int) * 3, 0, 255)
    with pytest.raises(ValueError, match="track 'reported' is saturated"):
        extract_tracks(sat)
    with pytest.raises(ValueError, match="no marker found on track 'tip'"):
        extract_tracks(images, dict(tracks_from_layout(lay), tip=TrackLine(0, 0)))  # a dark row
    with pytest.raises(ValueError, match="outside the"):
        extract_tracks(images, {"time": TrackLine(99, 0)})


def test_film_of_the_arm_plant():
    """ArmPlant (tau 0.15 s, a second pole at 150/s): the sway's tau is the
    first-order lag with the arm's phase at 0.5 Hz, ~1 % above tau (it tends to
    tau as f -> 0; its ramp lag tau + h/2 is the arm's 0.152 s)."""
    cfg = SwayConfig(plant="arm", tau=0.15, t_proprio=0.0416, t_camera=0.0188, display_latency=0.0291,
                     camera_phase=0.0013, duration=4.0, settle=1.2)
    rec = simulate_sway(cfg, NONE)
    e = estimate_sway(rec.frames.stamps, extract_tracks(rec.frames.images), F, H, cfg.t_camera)
    assert 0.1505 < e.tau.value < 0.1525
    assert abs(e.screen_latency.value - 0.0291) < 1e-4
    # The arm moves in 1 ms plant steps, which the film sees 0.5 ms early.
    assert abs(e.t_proprio.value - (rec.truth["t_proprio_realised"] + 0.0005)) < 2e-4
