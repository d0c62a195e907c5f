"""The rtvla arm: a 6-DOF Airbot-Play-like arm described in ``arm6.urdf``.

The URDF is the one source of truth for the joint limits; :func:`joint_limits`
reads them back through a ``MultibodyPlant`` so nothing is copied by hand.

- ``ARM_URDF``: path of the URDF (ships as package data of ``rtvla.models``).
- ``NUM_JOINTS``: 6.
- ``JOINT_NAMES``: ``("joint1", ..., "joint6")``, in plant order.
- ``HOME_Q``: the home pose (rad): shoulder leaned forward 0.5 rad, elbow bent
  1.2 rad, wrist pitched 1.0 rad, so the tool points down-forward about 0.42 m
  in front of the base; away from the elbow (q3 = 0) and wrist (q5 = 0)
  singularities and well inside the position limits.
- :func:`add_arm`: parse the URDF into a plant and weld its base to the world.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

ARM_URDF: Path = Path(__file__).resolve().with_name("arm6.urdf")
NUM_JOINTS: int = 6
JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, NUM_JOINTS + 1))
BASE_LINK: str = "base_link"
TOOL_FRAME: str = "tool0"

HOME_Q: np.ndarray = np.array([0.0, -0.5, 1.2, 0.0, 1.0, 0.0])
HOME_Q.flags.writeable = False


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits, in plant joint order (all arrays have shape (6,)).

    Args:
        lower: position lower limits, rad.
        upper: position upper limits, rad.
        velocity: symmetric velocity limits (|v| <= velocity), rad/s.
        effort: symmetric actuator effort limits (|u| <= effort), N m.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def add_arm(plant: MultibodyPlant, model_name_prefix: str = "") -> ModelInstanceIndex:
    """Parse the arm into ``plant`` (not yet finalized) and weld ``base_link``
    to the world frame at the origin. Returns the arm's model instance.

    If ``plant`` is registered with a SceneGraph the (visual-only) geometry is
    registered too; a plant without SceneGraph works as well.

    Args:
        plant: a MultibodyPlant that has not been finalized.
        model_name_prefix: optional scoped-name prefix, to add several arms.
    """
    if plant.is_finalized():
        raise ValueError("add_arm: plant is already finalized")
    (instance,) = Parser(plant, model_name_prefix=model_name_prefix).AddModels(file_name=str(ARM_URDF))
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName(BASE_LINK, instance),
        RigidTransform(),
    )
    return instance


@functools.cache
def _read_limits() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    plant = MultibodyPlant(0.0)
    instance = add_arm(plant)
    plant.Finalize()
    effort_by_joint = {}
    for i in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(i)
        effort_by_joint[actuator.joint().name()] = actuator.effort_limit()
    lower, upper, velocity, effort = [], [], [], []
    for name in JOINT_NAMES:
        joint = plant.GetJointByName(name, instance)
        lower.append(joint.position_lower_limits()[0])
        upper.append(joint.position_upper_limits()[0])
        velocity.append(joint.velocity_upper_limits()[0])
        effort.append(effort_by_joint[name])
    arrays = tuple(np.array(x, dtype=float) for x in (lower, upper, velocity, effort))
    for a in arrays:
        a.flags.writeable = False
    return arrays


def joint_limits() -> JointLimits:
    """The arm's joint limits, read from ``arm6.urdf`` through a MultibodyPlant.

    The arrays are read-only (shared between calls); copy them to modify.
    """
    lower, upper, velocity, effort = _read_limits()
    return JointLimits(lower=lower, upper=upper, velocity=velocity, effort=effort)
