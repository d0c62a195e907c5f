"""The speed model's features: from the server's messages only."""

import dataclasses

import numpy as np
import pytest

from rtvla.diagrams.closed_loop import build, simulate
from rtvla.diagrams.scenario import load_scenario
from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.speed.features import FEATURE_NAMES, chunk_features
from rtvla.models.surrogate_vla import SurrogateVla
from rtvla.models.tasks import KINDS, get_task
from rtvla.systems.messages import ActionChunk


@pytest.fixture(scope="module")
def kin():
    return ToolKinematics()


def relabelled(task):
    """The same task with every phase renamed, its kind rotated, and its
    tolerance and limits changed: nothing the policy's plan depends on."""
    phases = []
    for i, p in enumerate(task.phases):
        phases.append(dataclasses.replace(
            p, name=f"step{i}", kind=KINDS[(KINDS.index(p.kind) + 1) % len(KINDS)],
            tolerance=p.tolerance * 3.0 + 0.001, max_speed=0.01 + i, max_accel=None if p.max_accel else 5.0))
    return dataclasses.replace(task, name=task.name + "_relabelled", phases=tuple(phases))


def chunks_of(task, seed, kin):
    """Chunks a surrogate VLA makes for ``task`` from the same frames and readings."""
    vla = SurrogateVla(task, arm.HOME_Q, 50, 0.025, seed=seed, kinematics=kin)
    objects = task.sample_objects(seed)
    truth = np.concatenate([objects[o] for o in task.object_names])
    rng = np.random.default_rng(seed)
    out = []
    q = np.array(arm.HOME_Q)
    for k, s_start in enumerate(np.arange(0.0, task.demo_time, 0.9)):
        q_frame = q + rng.normal(0, 0.01, q.size)
        reading = np.concatenate([[0.1 * k], q_frame + rng.normal(0, 0.002, q.size)])
        w = vla.make_chunk(s_start, q, np.concatenate([q_frame, truth]), reading)
        out.append(ActionChunk(chunk_id=k + 1, request_id=k + 1, waypoints=w, dt_demo=0.025, s_start=s_start,
                               t_start=0.1 * k + 0.07, t_request=0.1 * k, t_answer=0.1 * k + 0.05,
                               frame_index=k, frame_stamp=0.1 * k - 0.03, reading_stamp=reading[0],
                               reading=reading, perceived=vla.perceived()))
        q = w[10]
    return out


@pytest.mark.parametrize("name", ["shirt_folding", "place_into_fixture", "pick_and_latch"])
def test_same_messages_give_the_same_features_whatever_the_phase_labels_and_limits(name, kin):
    task = get_task(name)
    other = relabelled(task)
    assert [p.name for p in other.phases] != [p.name for p in task.phases]
    a, b = chunks_of(task, 3, kin), chunks_of(other, 3, kin)
    assert len(a) == len(b) > 5
    for ca, cb in zip(a, b):
        np.testing.assert_array_equal(ca.waypoints, cb.waypoints)  # the same messages...
        np.testing.assert_array_equal(ca.perceived, cb.perceived)
        fa, fb = chunk_features(ca, kin), chunk_features(cb, kin)
        np.testing.assert_array_equal(fa, fb)  # ...the same features
        assert fa.shape == (len(FEATURE_NAMES),) and np.all(np.isfinite(fa))


def test_features_see_perception_noise_and_the_reading(kin):
    task = get_task("pick_and_latch")
    base = chunks_of(task, 3, kin)[4]
    f = chunk_features(base, kin)
    i_end, i_lag = FEATURE_NAMES.index("log_obj_dist_end"), FEATURE_NAMES.index("log_plan_to_reading")
    moved = dataclasses.replace(base, perceived=np.asarray(base.perceived) + 0.02)
    assert chunk_features(moved, kin)[i_end] != f[i_end]
    r = np.array(base.reading)
    r[2] += 0.05
    assert chunk_features(dataclasses.replace(base, reading=r), kin)[i_lag] > f[i_lag]


def test_a_chunk_before_any_frame_has_finite_fallback_features(kin):
    w = np.tile(arm.HOME_Q, (50, 1))
    c = ActionChunk(chunk_id=1, request_id=1, waypoints=w, dt_demo=0.025, s_start=0.0, t_start=0.07,
                    t_request=0.0, t_answer=0.05, perceived=np.full(9, np.nan))
    f = chunk_features(c, kin)
    assert np.all(np.isfinite(f))
    assert f[FEATURE_NAMES.index("log_obj_dist_end")] == pytest.approx(np.log10(1.001))
    assert f[FEATURE_NAMES.index("tool_v_max")] == 0.0


def test_the_closed_loop_chunks_carry_the_reading_and_perception_they_were_made_from():
    loop = build(load_scenario("latch", "{plant: {kind: lag}, duration: 1.5}"))
    sim, _ = simulate(loop)
    ctx = sim.get_context()
    chunks = [r["timed_chunk"].chunk for r in loop.executor.splice_log(loop.executor.GetMyContextFromRoot(ctx))
              if r.get("timed_chunk") is not None]
    assert len(chunks) >= 3
    objects = np.concatenate([loop.objects[o] for o in get_task("pick_and_latch").object_names])
    seen = [c for c in chunks if np.all(np.isfinite(c.perceived))]
    assert seen, "no chunk was made from a frame"
    for c in seen:
        assert c.reading.shape == (7,) and c.reading[0] == c.reading_stamp
        err = np.abs(c.perceived - objects)
        assert 0 < err.max() < 0.01  # perceived: near the truth, never exactly it
