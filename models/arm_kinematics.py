"""Tool kinematics of the rtvla arm: forward kinematics and inverse kinematics.

One small, separate MultibodyPlant (no SceneGraph, no dynamics stepping) with
its own context, so a task monitor or a policy can ask where the tool is, or
which joint positions reach a point, without touching a simulation's plant.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve

from rtvla.models import arm


class ToolKinematics:
    """Forward and inverse kinematics of the tool frame ``arm.TOOL_FRAME``."""

    def __init__(self):
        self.plant = MultibodyPlant(0.0)
        arm.add_arm(self.plant)
        self.plant.Finalize()
        self._context = self.plant.CreateDefaultContext()
        self._tool = self.plant.GetFrameByName(arm.TOOL_FRAME)
        self._world = self.plant.world_frame()
        self._origin = np.zeros((3, 1))
        self.limits = arm.joint_limits()
        # One IK program for every call (built on first use): each call swaps
        # in its goal's position constraint and its seed's cost, so the
        # program SNOPT sees is the one a fresh build would give (same
        # variables, constraints and costs, in the same order; the same
        # solutions to the bit, checked in tests/test_arm_kinematics.py), but
        # without rebuilding InverseKinematics (~15 % of a call). A policy
        # asks for a few solves per chunk.
        self._ik = None
        self._ik_position = None
        self._ik_cost = None

    def position(self, q) -> np.ndarray:
        """Tool position (3,) in the world (m) at joint positions ``q``."""
        self.plant.SetPositions(self._context, np.asarray(q, float))
        # The tool origin's position: the same numbers as the translation of
        # the tool frame's pose in the world, in one call fewer (a task
        # monitor asks every tick of a contact phase).
        return self.plant.CalcPointsPositions(self._context, self._tool, self._origin, self._world)[:, 0]

    def inverse(self, goal, q_seed=None, tolerance: float = 1e-6):
        """Joint positions putting the tool at ``goal`` (m), within the joint
        limits and close to ``q_seed`` (default home); ``None`` if unreachable."""
        seed = arm.HOME_Q if q_seed is None else np.asarray(q_seed, float)
        g = np.asarray(goal, float)
        # Checked before the shared program is touched, so a bad call cannot
        # leave half of its constraints in it.
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"ToolKinematics.inverse: goal must be 3 finite values (m), got {goal!r}")
        if seed.shape != (arm.NUM_JOINTS,) or not np.all(np.isfinite(seed)):
            raise ValueError(f"ToolKinematics.inverse: q_seed must be {arm.NUM_JOINTS} finite values (rad), "
                             f"got {q_seed!r}")
        if self._ik is None:
            self._ik = InverseKinematics(self.plant, with_joint_limits=True)
        ik = self._ik
        prog = ik.get_mutable_prog()
        # Out with the previous call's goal and seed, in with this call's; each
        # binding is recorded as soon as it is in the program.
        if self._ik_position is not None:
            prog.RemoveConstraint(self._ik_position)
            self._ik_position = None
        if self._ik_cost is not None:
            prog.RemoveCost(self._ik_cost)
            self._ik_cost = None
        self._ik_position = ik.AddPositionConstraint(self._tool, np.zeros(3), self._world,
                                                     g - tolerance, g + tolerance)
        self._ik_cost = prog.AddQuadraticErrorCost(np.eye(arm.NUM_JOINTS), seed, ik.q())
        prog.SetInitialGuess(ik.q(), seed)
        result = Solve(prog)
        if not result.is_success():
            return None
        q = result.GetSolution(ik.q())
        if np.linalg.norm(self.position(q) - g) > 10 * tolerance:
            return None
        return q
