"""ToolKinematics: forward and inverse kinematics of the tool frame."""

import numpy as np
import pytest
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from rtvla.models import arm
from rtvla.models.arm_kinematics import ToolKinematics


def _fresh_inverse(kin, goal, seed, tolerance=1e-6):
    """The IK a freshly built program gives (the reference for the reused one)."""
    ik = InverseKinematics(kin.plant, with_joint_limits=True)
    ik.AddPositionConstraint(kin._tool, np.zeros(3), kin._world, goal - tolerance, goal + tolerance)
    prog = ik.get_mutable_prog()
    prog.AddQuadraticErrorCost(np.eye(arm.NUM_JOINTS), seed, ik.q())
    prog.SetInitialGuess(ik.q(), seed)
    result = Solve(prog)
    return result.GetSolution(ik.q()) if result.is_success() else None


def test_inverse_reaches_the_goal_within_the_limits():
    kin = ToolKinematics()
    rng = np.random.default_rng(3)
    for _ in range(10):
        goal = kin.position(arm.HOME_Q + rng.uniform(-0.5, 0.5, arm.NUM_JOINTS))
        q = kin.inverse(goal)
        assert q is not None
        assert np.linalg.norm(kin.position(q) - goal) < 1e-5
        assert np.all(q >= kin.limits.lower - 1e-9) and np.all(q <= kin.limits.upper + 1e-9)


def test_unreachable_goal_gives_none_and_the_next_call_still_solves():
    kin = ToolKinematics()
    assert kin.inverse([5.0, 0.0, 0.0]) is None  # 5 m away: beyond the arm's reach
    goal = kin.position(arm.HOME_Q + 0.1)
    q = kin.inverse(goal)
    assert q is not None and np.linalg.norm(kin.position(q) - goal) < 1e-5


def test_reused_program_gives_a_fresh_programs_solutions_to_the_bit():
    # The program is built once and its goal constraint and seed cost are
    # swapped per call; the solutions must be those of a fresh build.
    kin, ref = ToolKinematics(), ToolKinematics()
    rng = np.random.default_rng(5)
    for i in range(40):
        seed = arm.HOME_Q + rng.uniform(-0.3, 0.3, arm.NUM_JOINTS)
        goal = ref.position(arm.HOME_Q + rng.uniform(-0.6, 0.6, arm.NUM_JOINTS))
        if i % 10 == 7:
            goal = np.array([5.0, 0.0, 0.0])  # an unreachable one in between
        expected = _fresh_inverse(ref, goal, seed)
        if expected is not None and np.linalg.norm(ref.position(expected) - goal) > 1e-5:
            expected = None
        got = kin.inverse(goal, q_seed=seed)
        if expected is None:
            assert got is None, i
        else:
            np.testing.assert_array_equal(got, expected)


def test_bad_goal_or_seed_is_named_and_leaves_the_program_as_it_was():
    kin = ToolKinematics()
    goal = kin.position(arm.HOME_Q + 0.1)
    q_before = kin.inverse(goal)
    with pytest.raises(ValueError, match="goal must be 3 finite"):
        kin.inverse([0.1, 0.2])
    with pytest.raises(ValueError, match="q_seed must be 6 finite"):
        kin.inverse(goal, q_seed=[0.0, float("nan"), 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(kin.inverse(goal), q_before)
