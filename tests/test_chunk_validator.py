"""The executor's chunk validator (``check_chunk``): every malformed kind the
server injects is rejected with a reason naming what is wrong; no valid chunk is."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from rtvla.models.chunk_plan import LIMIT_TOLERANCE, InvalidChunkError, check_chunk
from rtvla.models.server_faults import MALFORMED_KINDS, TIME_BACKWARDS, corrupt_waypoints
from rtvla.systems.client.chunk_executor import ChunkExecutor
from rtvla.systems.messages import ActionChunk, TimedChunk

LO, HI = np.array([-1.0, -2.0, -0.5]), np.array([1.0, 2.0, 2.5])
WORDS = {"nan": "not a finite position", "shape": "wrong shape", "limits": "outside the joint range",
         "time": "time going backwards"}


def timed(w, t_start=0.3, t_request=0.2, dt=0.02, chunk_id=4):
    c = ActionChunk(chunk_id=chunk_id, request_id=chunk_id, waypoints=np.asarray(w, float), dt_demo=dt,
                    s_start=0.0, t_start=t_start, t_request=t_request, t_answer=t_request + 0.05)
    return TimedChunk(chunk=c, step_durations=np.full(len(w) - 1, dt), speed_factors=np.ones(len(w) - 1),
                      method="uniform")


def malformed(w, kind, t_start, t_request):
    """The chunk the server publishes for ``kind`` (as AsyncPolicy does)."""
    bad = corrupt_waypoints(w, kind, HI)
    if kind == "shape":
        bad = bad[:len(w) // 2]
    return timed(bad, t_start=t_request - TIME_BACKWARDS if kind == "time" else t_start, t_request=t_request)


def executor(horizon):
    return ChunkExecutor(3, 0.004, 5, 400, 0.1, 0.03, np.zeros(3), position_limits=(LO, HI), chunk_horizon=horizon)


@pytest.mark.parametrize("kind", MALFORMED_KINDS)
def test_each_malformed_kind_is_rejected_naming_it(kind):
    w = np.linspace(np.zeros(3), np.full(3, 0.3), 10)
    ex = executor(10)
    ex.validate(timed(w))  # the good chunk passes
    with pytest.raises(InvalidChunkError, match=WORDS[kind]):
        ex.validate(malformed(w, kind, 0.3, 0.2))


def test_older_than_the_chunk_executing_is_time_going_backwards():
    w = np.linspace(np.zeros(3), np.full(3, 0.3), 10)
    with pytest.raises(InvalidChunkError, match="before the chunk executing"):
        executor(10).validate(timed(w, t_start=0.3), t_active=0.5)


def test_a_small_overshoot_is_not_garbage():
    w = np.linspace(np.zeros(3), HI + LIMIT_TOLERANCE / 2, 10)
    check_chunk(1, w, np.full(9, 0.02), 0.3, 3, 10, (LO, HI), 0.2)


@st.composite
def chunks(draw):
    H = draw(st.integers(2, 60))
    u = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=3 * H, max_size=3 * H))).reshape(H, 3)
    w = LO + u * (HI - LO)  # inside the joint range
    t_request = draw(st.floats(0.0, 100.0))
    t_start = t_request + draw(st.floats(0.0, 1.0))
    return H, w, t_request, t_start


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(chunks(), st.sampled_from(("valid",) + MALFORMED_KINDS))
def test_every_malformed_chunk_is_rejected_and_no_valid_one(chunk, kind):
    H, w, t_request, t_start = chunk
    ex = executor(H)
    if kind == "valid":
        ex.validate(timed(w, t_start=t_start, t_request=t_request))
        return
    if kind == "shape" and H < 2:
        return
    with pytest.raises(InvalidChunkError, match=WORDS[kind]):
        ex.validate(malformed(w, kind, t_start, t_request))
