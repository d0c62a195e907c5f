"""DelayedCamera: ports, and frames exact to the tick -- never early, never late."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from rtvla.systems.sensing.delayed_camera import DelayedCamera
from rtvla.systems.messages import Frame


def test_ports_and_feedthrough():
    cam = DelayedCamera(4, 30.0, 0.055, 0.033)
    assert cam.GetInputPort("world").size() == 4
    assert cam.GetOutputPort("last_capture").size() == 8
    assert not cam.HasAnyDirectFeedthrough()
    c = cam.CreateDefaultContext()
    cam.GetInputPort("world").FixValue(c, np.arange(4.0))
    assert cam.GetOutputPort("frame").Eval(c) is None  # nothing has arrived yet
    assert cam.GetOutputPort("last_capture").Eval(c)[0] == -1


@pytest.mark.parametrize("fps,t_camera,t_readout,phase", [
    (30.0, 0.055, 0.033, 0.0),     # docs/design.md, Reference figures
    (120.0, 0.0137, 0.0041, 0.002),  # delays that are not multiples of anything
    (10.0, 0.0, 0.0, 0.05),
])
def test_frames_exact_to_the_tick(fps, t_camera, t_readout, phase):
    # The world is a ramp held at 1 ms; a consumer polls the frame output every 1 ms.
    dt = 0.001
    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 10.0], [[0.0, 10.0]])))
    world = b.AddSystem(ZeroOrderHold(dt, 1))
    cam = b.AddSystem(DelayedCamera(1, fps, t_camera, t_readout, phase))
    b.Connect(src.get_output_port(), world.get_input_port())
    b.Connect(world.get_output_port(), cam.GetInputPort("world"))
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    cam_ctx = cam.GetMyContextFromRoot(ctx)
    seen = {}
    t = 0.0
    while t < 0.6:
        sim.AdvanceTo(t)
        f = cam.GetOutputPort("frame").Eval(cam_ctx)
        if f is not None:
            assert isinstance(f, Frame)
            assert f.t_available <= ctx.get_time() + 1e-9  # never early
            seen.setdefault(f.index, ctx.get_time())
        t = round(t + dt, 9)
    assert len(seen) >= 3
    for k, t_first in seen.items():
        t_exp = phase + k / fps
        stamp = t_exp + t_camera
        arrival = stamp + t_readout
        # First seen at the first poll at or after its arrival: exact to the
        # tick. (With no delay at all, a poll at the exposure instant itself
        # still sees the world before that instant's updates: the next one.)
        expected = math.ceil(arrival / dt - 1e-9) * dt
        if abs(expected - t_exp) < 1e-9:
            expected += dt
        assert t_first == pytest.approx(expected, abs=1e-9)
    # A frame's content is the world at its exposure (the value a sampler saw then).
    f = cam.GetOutputPort("frame").Eval(cam_ctx)
    t_exp = phase + f.index / fps
    assert f.t_exposure == pytest.approx(t_exp, abs=1e-12)
    assert f.stamp == pytest.approx(t_exp + t_camera, abs=1e-12)
    assert f.t_available == pytest.approx(t_exp + t_camera + t_readout, abs=1e-12)
    held = math.ceil(t_exp / dt - 1e-9) * dt - dt  # the ramp value in effect at t_exp
    assert f.content[0] == pytest.approx(max(held, 0.0), abs=1e-9)
    assert not f.content.flags.writeable


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="fps"):
        DelayedCamera(1, 0.0, 0.01, 0.01)
    with pytest.raises(ValueError, match="t_camera"):
        DelayedCamera(1, 30.0, -0.01, 0.01)
    with pytest.raises(ValueError, match="t_readout"):
        DelayedCamera(1, 30.0, 0.01, float("nan"))
    with pytest.raises(ValueError, match="phase"):
        DelayedCamera(1, 30.0, 0.01, 0.01, phase=0.05)
