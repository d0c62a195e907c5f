"""The usable chunk: the closed form against the same quantity measured from simulated runs."""

import math

import numpy as np
import pytest

from rtvla.analysis.bound.usable_chunk import (buried_prefix, kind_limits, max_speed, measured_usable_chunk,
                                               phase_speed_limits, reliable_horizon, usable_chunk)
from rtvla.analysis.rollout import EpisodeSpec, build_scenario
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import load_scenario


def _scaled(scale: float, mode: str = "rtc"):
    """The latch task, 5 s, with every delay scaled as ``rtvla sweep --delay-scale`` does."""
    return build_scenario(EpisodeSpec("latch", 1.0, mode, 0, "lag", scale, (),
                                      "{duration: 5.0, policy: {tail_drift: 0.02}}"))


@pytest.mark.parametrize("scale", [0.5, 1.0, 2.0, 3.0])
def test_closed_form_matches_simulated_usable_chunk(scale):
    s = _scaled(scale)
    r = run(s)
    m = measured_usable_chunk(r.chunks, r.frames, s)
    assert len(m) >= 10
    # Per chunk, the closed form at the chunk's own speed and tolerance.
    predicted = np.array([usable_chunk(s, sp, tol).usable for sp, tol in zip(m["speed"], m["tolerance"])])
    # Both tolerances occur (transit: the whole chunk; grasp: a shorter reliable horizon).
    assert m["tolerance"].nunique() >= 2
    # The frame's age at the request is uniform over a frame period, so single
    # chunks differ from the mean by up to half a period; the mean agrees
    # within a servo tick.
    assert abs(float(np.mean(m["usable"] - predicted))) < s.servo_period
    assert abs(float(m["buried_prefix"].mean()) - buried_prefix(s)) < s.servo_period
    assert np.all(np.abs(m["usable"] - predicted) < 0.5 / s.camera.fps + 2 * s.servo_period)


def test_baseline_modes_bury_the_latency_not_the_estimate():
    s = _scaled(1.0, "naive")
    r = run(s)
    m = measured_usable_chunk(r.chunks, r.frames, s)
    assert abs(float(m["buried_prefix"].mean()) - buried_prefix(s)) < s.servo_period
    rtc = _scaled(1.0)
    # rtc freezes predicted_latency (70 ms) > the latency (40-60 ms): more is buried.
    assert buried_prefix(rtc) > buried_prefix(s) + 0.005


def test_usable_chunk_shrinks_with_speed_and_delay_and_max_speed_is_its_zero():
    s = load_scenario("latch")
    u1, u2 = usable_chunk(s, 1.0, 0.0005), usable_chunk(s, 2.0, 0.0005)
    assert u2.usable < u1.usable
    assert math.isclose(u1.chunk_time - u1.buried_prefix - u1.unreliable_tail, u1.usable)
    smax = max_speed(s, 0.0005)
    assert math.isclose(smax, reliable_horizon(s, 0.0005) / buried_prefix(s), rel_tol=1e-6)
    assert usable_chunk(s, 0.99 * smax, 0.0005, retimer_cap=False).usable > 0
    assert usable_chunk(s, 1.01 * smax, 0.0005, retimer_cap=False).usable < 0
    slow = load_scenario("latch", "{delays: {t_camera: 0.2}}")
    assert max_speed(slow, 0.0005) < smax
    # A tighter tolerance trusts less of the chunk.
    assert reliable_horizon(s, 0.0002) < reliable_horizon(s, 0.002)


def test_fresh_observations_bind_precise_phases_without_compensation():
    s = load_scenario("fixture", "{policy: {compensate_delays: false}}")
    kinds = kind_limits(phase_speed_limits(s)).set_index("kind")["s_control"]
    c = load_scenario("fixture")
    kinds_c = kind_limits(phase_speed_limits(c)).set_index("kind")["s_control"]
    assert kinds["transit"] == kinds_c["transit"]
    assert kinds["precise"] < kinds_c["precise"]
    assert kinds["transit"] > kinds["precise"]


def test_bad_speed_is_an_error():
    with pytest.raises(ValueError, match="speed"):
        usable_chunk(load_scenario("default"), 0.0)
