"""add_servo_effects: a plant path with a ``ServoEffects`` around the plant.

::

    command --> ServoEffects --command_out--> plant (add_lag_plant / add_arm_plant)
                    ^ q_plant                   | q
                    +---------------------------+
    ServoEffects --q_link--> q (the link side), --q_read--> q_read (the encoder)

The result answers as the plant does (``PlantPorts``): ``command`` is the
effects' input, ``q`` the link position, ``v`` the plant's, ``q_read`` what
the encoder reads; ``set_initial_q`` rests both at ``q``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from rtvla.models import arm as arm_model
from rtvla.systems.plant.ports import PlantPorts
from rtvla.models.servo.effects import reading_shift
from rtvla.systems.plant.servo_effects import ServoEffects


def _arm_and_context():
    """The arm model (``rtvla.models.arm``) alone in a finalized MultibodyPlant, and a context of it."""
    plant = MultibodyPlant(0.0)
    arm_model.add_arm(plant)
    plant.Finalize()
    return plant, plant.CreateDefaultContext()


def arm_gravity():
    """``q -> g(q)``: the gravity generalized forces (N m) of the arm model
    (``rtvla.models.arm``), for ``gravity_sag``."""
    plant, ctx = _arm_and_context()

    def g(q):
        plant.SetPositions(ctx, q)
        return plant.CalcGravityGeneralizedForces(ctx)

    return g


def arm_acceleration_limits(scale: float = 1.0) -> np.ndarray:
    """Each joint's torque-equivalent acceleration (rad/s^2) with ``scale`` of
    its effort limit: what is left of ``scale x limit`` after holding the arm
    against gravity, over the joint's diagonal inertia (reflected inertia
    included), both at ``HOME_Q`` -- the acceleration that torque gives the
    joint alone, ignoring coupling; the LagPlant's stand-in for an effort
    limit. Where gravity takes it all, 1e-3 of ``scale x limit / inertia``
    (the lag cannot sag; it barely moves)."""
    plant, ctx = _arm_and_context()
    plant.SetPositions(ctx, np.asarray(arm_model.HOME_Q))
    available = float(scale) * arm_model.joint_limits().effort
    left = np.maximum(available - np.abs(plant.CalcGravityGeneralizedForces(ctx)), 1e-3 * available)
    return left / np.diag(plant.CalcMassMatrix(ctx))


def add_effort_windows(builder: DiagramBuilder, plant: PlantPorts, windows, scale: float, tau: float,
                       period: float, initial_q, name: str = "plant") -> PlantPorts:
    """The ``effort_saturation`` fault on a LagPlant: a ``ServoEffects``
    (``"<name>_effort"``) that saturates the servo's acceleration at ``scale``
    x ``arm_acceleration_limits`` inside ``windows`` only (the lag has no
    torques to clip)."""
    effects = {"acceleration_saturation": {"amax": arm_acceleration_limits(scale)}}
    servo = builder.AddNamedSystem(f"{name}_effort", ServoEffects(plant.num_joints, effects, tau, period, period,
                                                                initial_q, windows=windows))
    return dataclasses.replace(plant, command=servo.GetInputPort("command"),
                               set_initial_q=_put_in_front(builder, plant, servo))


def _put_in_front(builder: DiagramBuilder, plant: PlantPorts, servo: ServoEffects):
    """Wire ``servo`` between the command and ``plant`` (its ``command_out`` into the plant's command, the
    plant's ``q`` back into its ``q_plant``); returns the ``set_initial_q`` that sets both."""
    builder.Connect(servo.GetOutputPort("command_out"), plant.command)
    builder.Connect(plant.q, servo.GetInputPort("q_plant"))

    def set_initial_q(root_context, q) -> None:
        plant.set_initial_q(root_context, q)
        servo.set_initial_q(servo.GetMyMutableContextFromRoot(root_context), q)

    return set_initial_q


def add_servo_effects(builder: DiagramBuilder, plant: PlantPorts, effects: dict, tau: float, period: float,
                      sample_period: float, initial_q, name: str = "plant") -> PlantPorts:
    """Add a ``ServoEffects`` named ``"<name>_effects"`` around ``plant``
    (already in ``builder``) and return the wrapped plant's ports; its
    ``reading_shift`` (s) is to be taken off the sensor's t_proprio.

    Args: as ``ServoEffects`` (``effects``: ``{name: {param: values}}``;
    ``tau``: the plant's nominal lag; ``sample_period``: the plant's output step).
    """
    shift = reading_shift(effects, period)
    gravity = arm_gravity() if "gravity_sag" in effects else None
    servo = builder.AddNamedSystem(f"{name}_effects", ServoEffects(
        plant.num_joints, effects, tau, period, sample_period, initial_q, gravity=gravity, reading_shift=shift))
    set_initial_q = _put_in_front(builder, plant, servo)
    return dataclasses.replace(plant, command=servo.GetInputPort("command"), q=servo.GetOutputPort("q_link"),
                               q_read=servo.GetOutputPort("q_read"), set_initial_q=set_initial_q,
                               rest_reading=servo.rest_reading, reading_shift=shift)
