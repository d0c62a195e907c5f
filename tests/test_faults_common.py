"""The shared fault pieces: seeded draws, windows, attribution, and the episode's fault keys."""

import numpy as np
import pytest

from rtvla.diagrams.closed_loop import fault_summary
from rtvla.models.faults import FaultEvent, fault_hits, fault_rng, fault_windows, faults_before


def test_draws_are_pure_functions_of_seed_name_and_index():
    a = fault_rng(3, "camera_drop", 17).random()
    assert a == fault_rng(3, "camera_drop", 17).random()
    assert a != fault_rng(3, "camera_freeze", 17).random()
    assert a != fault_rng(4, "camera_drop", 17).random()
    assert a != fault_rng(3, "camera_drop", 18).random()


def test_hit_rate_matches_the_rate():
    hits = np.mean([fault_hits(0, "reading_drop", k, 0.2) for k in range(20000)])
    assert hits == pytest.approx(0.2, abs=0.01)
    assert not any(fault_hits(0, "reading_drop", k, 0.0) for k in range(1000))
    assert all(fault_hits(0, "reading_drop", k, 1.0) for k in range(1000))


def test_windows_do_not_overlap_and_arrive_at_the_rate():
    w = fault_windows(1, "server_silence", 0.5, (0.2, 0.4), 4000.0)
    starts = np.array([a for a, _ in w])
    ends = np.array([b for _, b in w])
    assert np.all(starts[1:] > ends[:-1])
    assert np.all((ends - starts >= 0.2) & (ends - starts <= 0.4))
    # Poisson arrivals at 0.5/s after each window: mean gap = 1/0.5 + mean length 0.3.
    assert np.mean(np.diff(starts)) == pytest.approx(2.3, rel=0.05)
    assert fault_windows(1, "server_silence", 0.0, (0.2, 0.4), 10.0) == []
    assert w == fault_windows(1, "server_silence", 0.5, (0.2, 0.4), 4000.0)


def test_attribution_names_the_faults_active_before_a_failure():
    events = [FaultEvent("camera_drop", 1.0, 1.0), FaultEvent("inference_stall", 4.0, 5.5),
              FaultEvent("camera_drop", 6.0, 6.0), FaultEvent("reading_stale", 9.0, 9.0)]
    assert faults_before(events, 7.0, window=2.0) == ["camera_drop", "inference_stall"]
    assert faults_before(events, 3.5, window=2.0) == []
    assert faults_before(events, float("nan")) == []


def test_fault_summary_uses_the_first_intervention_or_the_failure():
    events = [FaultEvent("camera_drop", 1.0, 1.0), FaultEvent("mpc_failure", 8.0, 8.0)]
    plain = fault_summary(events, {"failure_time": 8.5})
    assert plain == {"n_faults": 2, "faults": "camera_drop:1; mpc_failure:1", "failure_faults": "mpc_failure"}
    first = fault_summary(events, {"failure_time": 8.5, "interventions": [{"time": 1.5}, {"time": 8.5}]})
    assert first["failure_faults"] == "camera_drop"
    assert fault_summary([], {"failure_time": float("nan")}) == {"n_faults": 0, "faults": "", "failure_faults": ""}
