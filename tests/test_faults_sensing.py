"""The sensing and arm faults: camera drops and freezes, reading drops and stale
repeats, effort saturation -- each at its rate, with its response, and off by default."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from rtvla.diagrams.closed_loop import build, fault_events, run, simulate
from rtvla.diagrams.fault_wiring import effort_windows
from rtvla.diagrams.scenario import ScenarioError, load_scenario, validate
from rtvla.models.reading_check import is_stale, predicted_motion
from rtvla.models.servo.lag import pole
from rtvla.models.state_estimator import LagStateEstimator
from rtvla.systems.plant.with_effects import arm_acceleration_limits
from rtvla.systems.sensing.delayed_camera import DROPPED, FROZEN, CameraFaults, DelayedCamera
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor
from rtvla.systems.sensing.reading_faults import ReadingFaults
from rtvla.systems.sensing.reading_guard import ReadingGuard
from rtvla.systems.server.frame_guard import FrameGuard

H = 0.004
CHAIN = ("{plant: {kind: lag}, speed: {factor: 2}, retimer: {method: accel_sqp}, command: {kind: mpc}, "
         "policy: {compensate_delays: true}, duration: %g, faults: %s}")


@pytest.mark.parametrize("override,field", [
    ("{camera_drop: {rate: 1.5}}", "faults.camera_drop.rate"),
    ("{camera_freeze: {rate: -0.1}}", "faults.camera_freeze.rate"),
    ("{reading_drop: {rate: 2}}", "faults.reading_drop.rate"),
    ("{reading_stale: {resolution: 0}}", "faults.reading_stale.resolution"),
    ("{effort_saturation: {scale: 1.5}}", "faults.effort_saturation.scale"),
    ("{effort_saturation: {duration: [1.0, 0.5]}}", "faults.effort_saturation.duration"),
])
def test_bad_fault_fields_name_the_field(override, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        validate(load_scenario("default", "{faults: %s}" % override), num_joints=6)


# ------------------------------------------------------------------ camera

def _camera_run(faults, t_end=20.0, guard=False):
    """A camera on a ramp world (every frame distinct); the frame seen every tick."""
    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 100.0], [[0.0, 100.0]])))
    world = b.AddSystem(ZeroOrderHold(H, 1))
    cam = b.AddSystem(DelayedCamera(1, 30.0, 0.055, 0.033, faults=faults))
    b.Connect(src.get_output_port(), world.get_input_port())
    b.Connect(world.get_output_port(), cam.GetInputPort("world"))
    out = cam.GetOutputPort("frame")
    g = None
    if guard:
        g = b.AddSystem(FrameGuard(H))
        b.Connect(out, g.get_input_port())
        out = g.get_output_port()
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    seen, t = [], 0.0
    while t < t_end:
        sim.AdvanceTo(t)
        seen.append((t, out.Eval(out.get_system().GetMyContextFromRoot(ctx))))
        t = round(t + H, 9)
    return cam, g, sim, seen


def test_camera_drop_at_its_rate_and_the_newest_arrived_frame_is_kept():
    faults = CameraFaults(seed=3, drop_rate=0.2)
    cam, _, sim, seen = _camera_run(faults)
    codes = np.array([faults.code(k) for k in range(600)])
    assert np.mean(codes == DROPPED) == pytest.approx(0.2, abs=0.04)
    events = cam.fault_events(cam.GetMyContextFromRoot(sim.get_context()))
    n_exposed = int(cam.GetOutputPort("last_capture").Eval(cam.GetMyContextFromRoot(sim.get_context()))[0]) + 1
    assert len(events) == int(np.sum(codes[:n_exposed] == DROPPED)) > 0
    assert {e.name for e in events} == {"camera_drop"}
    for t, f in seen:
        if f is None:
            continue
        assert faults.code(f.index) != DROPPED
        # The newest frame that did arrive, with its own stamp (content = the world at its exposure).
        arrived = [k for k in range(f.index, f.index + 40) if faults.code(k) != DROPPED
                   and cam.exposure_time(k) + 0.088 <= t + 1e-9]
        assert arrived[-1] == f.index
        assert f.stamp == pytest.approx(cam.exposure_time(f.index) + 0.055)
        assert f.content[0] == pytest.approx(f.t_exposure, abs=H + 1e-9)


def test_camera_freeze_repeats_content_and_the_frame_guard_keeps_the_last_distinct_frame():
    faults = CameraFaults(seed=5, freeze_rate=0.25)
    cam, guard, sim, seen = _camera_run(faults, guard=True)
    codes = np.array([faults.code(k) for k in range(600)])
    assert np.mean(codes[1:] == FROZEN) == pytest.approx(0.25, abs=0.05)
    fresh = 0
    for t, f in seen:
        if f is None:
            continue
        # Never a frozen frame paired as fresh: the content is the world at the frame's own exposure.
        assert faults.code(f.index) != FROZEN
        assert f.content[0] == pytest.approx(f.t_exposure, abs=H + 1e-9)
        fresh += 1
    assert fresh > 0
    found = guard.detections(guard.GetMyContextFromRoot(sim.get_context()))
    arrived = [cam.exposure_time(k) + 0.088 for k in range(600)]
    t_last = seen[-1][0] - H  # the last tick whose update has run
    frozen_seen = [k for k in range(1, 600) if codes[k] == FROZEN and arrived[k] < t_last]
    assert [k for _, k in found if arrived[k] < t_last] == frozen_seen  # each once, when it arrived
    assert all(t >= arrived[k] - 1e-9 for t, k in found)


def test_camera_faults_off_change_nothing():
    _, _, _, plain = _camera_run(None, t_end=2.0)
    cam, _, _, off = _camera_run(CameraFaults(seed=1), t_end=2.0)
    assert cam.faults is None and not cam.HasOutputPort("faults")
    assert [(t, None if f is None else (f.index, f.stamp, tuple(f.content))) for t, f in plain] == \
           [(t, None if f is None else (f.index, f.stamp, tuple(f.content))) for t, f in off]


# ------------------------------------------------------------------ readings

def _reading_run(drop, stale, commands=None, guard_resolution=None, t_end=8.0, t_proprio=0.05):
    """A sensor on a sine world (every reading distinct), through ReadingFaults
    (and a ReadingGuard fed constant ``commands``); readings seen at each tick."""
    b = DiagramBuilder()
    times = np.linspace(0.0, 20.0, 2001)
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, np.sin(times)[None, :])))
    world = b.AddSystem(ZeroOrderHold(H, 1))
    b.Connect(src.get_output_port(), world.get_input_port())
    sensor = add_proprio_sensor(b, 1, H, H, t_proprio, np.zeros(1))
    b.Connect(world.get_output_port(), sensor.q_true)
    faults = b.AddSystem(ReadingFaults(1, H, 7, drop, stale))
    b.Connect(sensor.reading, faults.get_input_port())
    out, guard = faults.get_output_port(), None
    if guard_resolution is not None:
        guard = b.AddSystem(ReadingGuard(1, H, 0.1, t_proprio, guard_resolution))
        cmd = b.AddSystem(ConstantVectorSource(np.array([commands])))
        b.Connect(faults.get_output_port(), guard.GetInputPort("reading"))
        b.Connect(cmd.get_output_port(), guard.GetInputPort("command"))
        out = guard.GetOutputPort("reading")
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sensor.set_initial_q(ctx, np.zeros(1))
    first = sensor.reading.Eval(sensor.reading.get_system().GetMyContextFromRoot(ctx))
    faults.set_initial_reading(faults.GetMyMutableContextFromRoot(ctx), first)
    if guard is not None:
        guard.set_initial_reading(guard.GetMyMutableContextFromRoot(ctx), first, np.zeros(1))
    raw, seen, t = [], [], 0.0
    while t < t_end:
        sim.AdvanceTo(t)
        raw.append(sensor.reading.Eval(sensor.reading.get_system().GetMyContextFromRoot(ctx)).copy())
        seen.append(out.Eval(out.get_system().GetMyContextFromRoot(ctx)).copy())
        t = round(t + H, 9)
    return faults, guard, sim, np.array(raw), np.array(seen)


def test_reading_drop_holds_the_last_reading_with_its_own_stamp():
    faults, _, sim, raw, seen = _reading_run(0.3, 0.0)
    k = np.rint(raw[:, 0] / H).astype(int)
    dropped = np.array([faults.code(int(i)) == "drop" for i in k])
    assert dropped[2:].mean() == pytest.approx(0.3, abs=0.04)
    assert np.array_equal(seen[~dropped], raw[~dropped])
    for i in np.flatnonzero(dropped)[:200]:
        assert np.array_equal(seen[i], seen[i - 1])  # held, old stamp and all
        assert seen[i][0] < raw[i][0]
    events = faults.fault_events(faults.GetMyContextFromRoot(sim.get_context()))
    assert len(events) == len(set(k[dropped])) and {e.name for e in events} == {"reading_drop"}


def test_reading_stale_repeats_q_under_a_new_stamp_and_the_guard_holds_it():
    faults, guard, sim, raw, seen = _reading_run(0.0, 0.3, commands=1.0, guard_resolution=1e-9)
    k = np.rint(raw[:, 0] / H).astype(int)
    stale = np.array([faults.code(int(i)) == "stale" for i in k])
    assert stale[2:].mean() == pytest.approx(0.3, abs=0.04)
    # The guard: a stale reading (constant command 1.0 far from the arm's q, so
    # it must have moved; from t = 0 on, before it the arm rested) is treated
    # as dropped -- the last accepted reading held.
    assert np.array_equal(seen[~stale], raw[~stale])
    stale &= k > 14  # the reading's position measured after t = 0 (t_proprio = 12.5 ticks)
    for i in np.flatnonzero(stale)[:200]:
        assert np.array_equal(seen[i], seen[i - 1]) and seen[i][0] < raw[i][0]
    found = guard.stale_found(guard.GetMyContextFromRoot(sim.get_context()))
    assert len(set(k[stale])) <= found <= len(set(k[stale])) + 5
    # Without the guard the consumer would get the old q under the new stamp.
    _, _, _, raw2, unguarded = _reading_run(0.0, 0.3)
    i = np.flatnonzero(stale)[5]
    assert unguarded[i][0] == raw2[i][0] and unguarded[i][1] == unguarded[i - 1][1]


def test_stale_rule_cannot_tell_a_repeat_at_rest():
    a = pole(H, 0.1)
    q = np.array([0.3, -0.2])
    assert not is_stale(q, q, np.tile(q, (5, 1)), a, 1e-9)  # told to stay: a repeat is accepted
    assert is_stale(q, q, np.tile(q + 0.01, (5, 1)), a, 1e-6)
    assert not is_stale(q + 1e-12, q, np.tile(q + 0.01, (5, 1)), a, 1e-6)  # not bit-identical: fresh
    assert not is_stale(q, q, np.tile(q + 1e-6, (1, 1)), a, 1e-6)  # motion below the resolution
    assert predicted_motion(q, np.zeros((0, 2)), a) == 0.0


def test_reading_faults_off_change_nothing():
    _, _, _, raw, seen = _reading_run(0.0, 0.0, t_end=1.0)
    np.testing.assert_array_equal(raw, seen)


def test_estimator_replays_from_a_held_readings_own_stamp():
    # The lag simulated exactly; a reading held k ticks (dropped ones after it)
    # must give the same estimate as the lag itself, with the history long enough.
    tau, t_proprio, h = 0.1, 0.05, H
    a = pole(h, tau)
    rng = np.random.default_rng(0)
    y = rng.normal(size=(400, 2))
    q = np.zeros((401, 2))
    for j in range(400):
        q[j + 1] = a * q[j] + (1 - a) * y[j]
    D = int(round(t_proprio / h))
    est = LagStateEstimator(h, tau, t_proprio, history=16 + 64, sample_period=h)
    T = 300  # estimate q at tick T (the command of tick T - 1 the last held)
    for held in (0, 1, 5, 30, 60):
        stamp = (T - 1 - held) * h  # the reading stamped t_k holds q at tick k - D
        got = est.estimate(T * h, stamp, q[T - 1 - held - D], y[T - est.history:T])
        np.testing.assert_allclose(got, q[T], atol=1e-12)


# ------------------------------------------------------------------ effort saturation

def test_effort_windows_arrive_at_the_rate_and_are_off_by_default():
    s = load_scenario("latch", CHAIN % (400.0, "{effort_saturation: {rate: 0.5, duration: [0.2, 0.6], scale: 0.3}}"))
    w = effort_windows(s)
    assert len(w) / 400.0 == pytest.approx(1 / (2.0 + 0.4), rel=0.15)
    assert all(0.2 <= b - a <= 0.6 for a, b in w)
    assert effort_windows(load_scenario("latch")) == []
    full, weak = arm_acceleration_limits(1.0), arm_acceleration_limits(0.3)
    assert np.all(weak > 0) and np.all(weak <= 0.3 * full) and weak[1] < 0.3 * full[1]  # gravity takes its part


@pytest.mark.parametrize("kind,scale", [("lag", 0.26), ("arm", 0.3)])
def test_effort_saturation_lags_the_arm_names_the_fault_and_leaves_the_command(kind, scale):
    faults = "{effort_saturation: {rate: 0.5, duration: [0.5, 2.0], scale: %g}}" % scale
    over = CHAIN.replace("kind: lag", f"kind: {kind}")
    base = run(load_scenario("latch", over % (12.0, "{}")))
    hit = run(load_scenario("latch", over % (12.0, faults)))
    windows = effort_windows(load_scenario("latch", over % (12.0, faults)))
    first = windows[0][0]
    cols = [f"plant.q[{i}]" for i in range(6)]
    before = base.log["time"] < first
    # Before the first window nothing differs; in the windows the arm lags.
    np.testing.assert_array_equal(base.log.loc[before, cols].values, hit.log.loc[before[:len(hit.log)], cols].values)
    m = min(len(base.log), len(hit.log))
    assert np.abs(base.log[cols].values[:m] - hit.log[cols].values[:m]).max() > 1e-3
    assert hit.summary["n_faults"] >= 1 and "effort_saturation" in hit.summary["faults"]
    if not hit.summary["success"]:
        assert "effort_saturation" in hit.summary["failure_faults"]


def test_all_sensing_faults_off_build_the_same_diagram():
    plain = build(load_scenario("latch", CHAIN % (1.0, "{}")))
    names = [x.get_name() for x in plain.diagram.GetSystems()]
    assert not {"reading_faults", "reading_guard", "frame_guard"} & set(names)
    assert not any("effort" in n for n in names)
    on = build(load_scenario("latch", CHAIN % (1.0, "{reading_stale: {rate: 0.1}, camera_freeze: {rate: 0.1}, "
                                                     "effort_saturation: {rate: 20.0}}")))
    names = {x.get_name() for x in on.diagram.GetSystems()}
    assert {"reading_faults", "reading_guard", "frame_guard", "plant_effort"} <= names
    # Frames may be older: the policy keeps 1 s more readings to pair them; held readings: 64 more commands.
    assert (on.policy._hist_len - plain.policy._hist_len) * H == pytest.approx(1.0, abs=H)
    assert on.mpc.command_history(on.mpc.CreateDefaultContext()).shape[0] == \
        plain.mpc.command_history(plain.mpc.CreateDefaultContext()).shape[0] + 64


def test_closed_loop_gathers_the_camera_and_reading_events():
    s = load_scenario("latch", CHAIN % (3.0, "{camera_drop: {rate: 0.2}, reading_drop: {rate: 0.2}}"))
    loop = build(s)
    sim, _ = simulate(loop)
    names = {e.name for e in fault_events(loop, sim.get_context())}
    assert names == {"camera_drop", "reading_drop"}
