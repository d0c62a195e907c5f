"""SurrogateVla: starts at the prefix end, aims at what it sees, drifts in its tail,
corrects only from fresh frames."""

import numpy as np
import pytest

from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.surrogate_vla import SurrogateVla, SurrogateVlaParams, min_jerk
from rtvla.models.tasks import get_task

KIN = ToolKinematics()
TASK = get_task("pick_and_latch")


def content(objs, q=arm.HOME_Q):
    return np.concatenate([q, np.concatenate([objs[n] for n in TASK.object_names])])


def make(**kw):
    return SurrogateVla(TASK, arm.HOME_Q, 50, 0.025, SurrogateVlaParams(**kw), seed=3, kinematics=KIN)


def test_min_jerk_ends():
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == pytest.approx(0.5)


def test_chunk_starts_at_the_prefix_end_and_reaches_the_seen_goal():
    objs = TASK.sample_objects(1)
    v = make(perception_noise=0.0, tail_drift=0.0)
    q_start = arm.HOME_Q + 0.01
    w = v.make_chunk(0.0, q_start, content(objs), None)
    assert w.shape == (50, 6)
    np.testing.assert_allclose(w[0], q_start, atol=1e-12)
    # At the end of the first phase's move the (noise-free) belief's goal is reached.
    s_goal = TASK.phases[0].duration - TASK.phases[0].dwell
    w2 = v.make_chunk(s_goal, v.demo_q(s_goal)[0], content(objs), None)
    goal = objs[TASK.phases[0].target] + np.asarray(TASK.phases[0].offset)
    assert np.linalg.norm(KIN.position(w2[0]) - goal) < 1e-5


def test_tail_drifts_quadratically():
    objs = TASK.sample_objects(1)
    a = make(perception_noise=0.0, tail_drift=0.0).make_chunk(1.0, arm.HOME_Q, content(objs), None)
    b = make(perception_noise=0.0, tail_drift=0.05).make_chunk(1.0, arm.HOME_Q, content(objs), None)
    dev = np.linalg.norm(b - a, axis=1)
    u = 0.025 * np.arange(50)
    np.testing.assert_allclose(dev, 0.05 * u * u, atol=1e-12)


def test_only_fresh_frames_correct_the_belief():
    objs = TASK.sample_objects(2)
    v = make(perception_noise=0.003, memory=0.5)
    c = content(objs)
    b1 = v.observe(c).copy()
    assert np.array_equal(v.observe(c), b1) and v.n_fresh == 1  # the same frame: nothing new
    truth = np.array([objs[n] for n in TASK.object_names])
    errs = [np.abs(b1 - truth).mean()]
    for k in range(1, 30):
        objs_k = {n: objs[n] for n in objs}
        errs.append(np.abs(v.observe(content(objs_k, arm.HOME_Q + 1e-6 * k)) - truth).mean())
    assert v.n_fresh == 30
    assert np.mean(errs[10:]) < 0.8 * errs[0]  # fusing fresh frames shrinks the error


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="memory"):
        SurrogateVlaParams(memory=1.0)
    with pytest.raises(ValueError, match="perception_noise"):
        SurrogateVlaParams(perception_noise=-1)
    v = make()
    # Nothing seen yet: it holds where the plan is.
    np.testing.assert_array_equal(v.make_chunk(0.0, arm.HOME_Q, None, None), np.tile(arm.HOME_Q, (50, 1)))
    with pytest.raises(ValueError, match="no frame has arrived"):
        v.observe(None)
    with pytest.raises(ValueError, match="expected n \\+ 3K"):
        v.make_chunk(0.0, arm.HOME_Q, np.zeros(7), None)
