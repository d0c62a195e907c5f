"""ArmPlant: the 6-DOF arm (a MultibodyPlant) behind a PD position servo.

This is the plant that ``LagPlant`` idealises: the rigid-body arm of
``rtvla/models/arm6.urdf`` (with geared-servo reflected inertia) whose joints
are driven by a per-joint PD position servo with gravity feed-forward, tuned so
that each joint follows its target like the first-order lag
``q' = (y - q) / tau`` the MPC assumes.

Ports (same names and sizes as ``LagPlant``, n = 6):

- input  ``command`` (n, rad): position target ``y``; clamped to the joint
  position limits, sampled every ``period`` (at ``t_k = k * period``) and held
  in between, as a servo would.
- output ``q`` (n, rad): joint positions (the plant's discrete state).
- output ``v`` (n, rad/s): joint velocities (the plant's discrete state).

No output depends directly on ``command`` (the hold and the plant are both
discrete states), so ``ArmPlant`` can sit in a loop with a controller.
``add_arm_plant`` adds its leaves to the caller's ``DiagramBuilder`` as
``"<name>/<element>"`` and returns its ports (``ArmPlantPorts``).

The servo
---------
Per joint, with ``y_h`` the held target and ``g_h`` the held torque that
balances gravity (both sampled every ``period``)::

    u = Kp (y_h - q) - Kd v + g_h,      applied = clamp(u, +-effort_limit)

i.e. a PD on the desired state ``[y_h, 0]`` against the plant state ``[q, v]``,
recomputed every plant step. The held part ``Kp y_h + g_h`` is the output of
the hold (a ``LinearSystem``) and drives the plant's actuation input; the
feedback ``-Kp q - Kd v`` (a ``MatrixGain`` on the plant state) drives the
arm's model-instance actuation input. MultibodyPlant adds the two before it
clamps the sum to the effort limits, so no ``Adder`` is needed (one leaf
fewer on every plant step; the sum is the same to the bit).

*Gains* and *discrete stability*: ``rtvla.models.arm_servo`` (the gains
are placed on the nominal inertia at ``HOME_Q``; ``add_arm_plant`` raises if
the explicit PD step is unstable).

*Gravity feed-forward.* ``g`` comes from Drake's ``InverseDynamics`` in
``kGravityCompensation`` mode, sampled with the command every ``period`` (as
the host side of a position servo sends it), not every plant step:
evaluated every 1 ms step it would redo the kinematics on its own context
at every plant step. The error is ``dg/dq * v * period``, below 0.1 N m at
3 rad/s (< 1e-3 rad of deflection), and zero at rest.

*Effort limits.* Since Drake v1.51 (RobotLocomotion/drake#24115, closing
#24110) MultibodyPlant itself clamps the actuation input to
``JointActuator::effort_limit()`` in every plant mode (discrete TAMSI and SAP,
and continuous), not only for its implicit PD actuators; older docs said the
limit was unused, "for bookkeeping". Checked on 1.51.1: a 100 N m command on
joint 1 moves the arm exactly as 18 N m does, and ``net_actuation`` reports
18. So the servo output is clamped by the plant, from the URDF limits (one
source of truth), at no cost; a ``Saturation`` in front would be redundant.
``effort_saturation=False`` removes the plant's limits
(``RemoveAllJointActuatorEffortLimits``).

*Position limits.* The TAMSI solver does not enforce joint position limits
(only SAP does, as constraints; see RobotLocomotion/drake#13245); a command
beyond a limit would drive the joint through it. So the servo clamps its
target to the limits (a ``Saturation`` evaluated only when the hold samples),
as servo firmware does with soft limits. The loop is overdamped, so q stays
within the limits up to small coupling transients.

*Plant.* Discrete ``MultibodyPlant`` (``plant_step``, default 1 ms), no
SceneGraph, no contact, TAMSI solver (cheaper per step than SAP) and
unsampled output ports (a sampled port adds an unrestricted update with a
snapshot that only force outputs need, which we do not export). The PD is a
stateless ``MatrixGain``, not a ``PidController``: that one's integral state
is continuous, so the Simulator would run its integrator between the
discrete events, even with ``ki = 0``. What each choice costs per step:
``docs/results/stage_costs.md``.

Everything between the plant and its ports is chosen for the
per-step cost, since the whole diagram is stepped every ``plant_step``: the
``q`` / ``v`` split is a ``Selector`` (a ``Demultiplexer``'s outputs depend on
time, so each step would invalidate them and everything downstream), and so
is the hold's sample of ``[target, g]``; see ``rtvla.systems.plumbing``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain, Saturation

from rtvla.models import arm as arm_model
from rtvla.models.arguments import positive_finite
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU
from rtvla.models.arm_servo import ArmServo, design_servo
from rtvla.systems.plant.effort_limit import EffortLimit
from rtvla.systems.plant.ports import PlantPorts
from rtvla.systems.plumbing import concatenate, split


@dataclass(frozen=True)
class ArmPlantPorts(PlantPorts):
    """``PlantPorts`` of the arm, plus ``plant`` (the finalized MultibodyPlant,
    a leaf of the caller's diagram) and ``servo`` (an ``ArmServo``)."""

    plant: MultibodyPlant = None
    servo: ArmServo = None


def check_q(what: str, q, limits) -> np.ndarray:
    """``q`` as 6 finite values within ``limits``, or a ValueError saying ``what`` is wrong."""
    q = np.array(q, dtype=float)
    n = arm_model.NUM_JOINTS
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{what} must be {n} finite values, got {q!r}")
    if np.any(q < limits.lower) or np.any(q > limits.upper):
        raise ValueError(f"{what} must be within the joint limits [{limits.lower}, {limits.upper}], got {q!r}")
    return q


def _add_multibody_arm(builder, name, plant_step, effort_saturation, q0) -> tuple:
    """The finalized MultibodyPlant of the arm, and the arm's model instance."""
    n = arm_model.NUM_JOINTS
    plant = builder.AddNamedSystem(f"{name}/plant", MultibodyPlant(plant_step))
    instance = arm_model.add_arm(plant)
    # No contact: TAMSI is the cheapest discrete solver; unsampled ports
    # make the step a plain discrete update (see module docstring).
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
    plant.SetUseSampledOutputPorts(False)
    # Effort limits: MultibodyPlant (Drake >= 1.51, drake#24115) clamps the
    # actuation input to each JointActuator's effort_limit in every mode,
    # so the URDF limits saturate the servo torque without a Saturation
    # system; to disable saturation the limits must be removed.
    if not effort_saturation:
        plant.RemoveAllJointActuatorEffortLimits()
    plant.Finalize()
    if not np.array_equal(plant.MakeActuationMatrix(), np.eye(n)):
        raise RuntimeError("ArmPlant: expected one actuator per joint, in joint order")
    plant.SetDefaultPositions(q0)
    return plant, instance


def _add_hold(builder, name, plant, target, servo: ArmServo):
    """The sample-and-hold of the target (and of the gravity torque), every period.

    A discrete LinearSystem x[k+1] = u[k], y = C x behaves as a ZeroOrderHold
    (samples at t = k*period, no feedthrough, reads its input only at its
    updates) but, unlike ZeroOrderHold, has a configurable default state, so
    a default context starts at rest at initial_q instead of holding a zero
    target for the first period."""
    n, period, kp = arm_model.NUM_JOINTS, servo.period, np.diag(servo.kp)
    if not servo.gravity_compensation:
        hold = builder.AddNamedSystem(
            f"{name}/hold", LinearSystem(np.zeros((n, n)), np.eye(n), kp, np.zeros((n, n)), period))
        builder.Connect(target.get_output_port(), hold.get_input_port())
        return hold
    gravity = builder.AddNamedSystem(
        f"{name}/gravity_compensation",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation),
    )
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
    sample = builder.AddNamedSystem(f"{name}/sample", concatenate([n, n]))
    builder.Connect(target.get_output_port(), sample.get_input_port(0))
    builder.Connect(gravity.get_output_port_generalized_force(), sample.get_input_port(1))
    # state [y_h; g_h]; output Kp y_h + g_h (the feed-forward part of u)
    hold = LinearSystem(
        np.zeros((2 * n, 2 * n)), np.eye(2 * n), np.hstack([kp, np.eye(n)]), np.zeros((n, 2 * n)), period
    )
    hold = builder.AddNamedSystem(f"{name}/hold", hold)
    builder.Connect(sample.get_output_port(), hold.get_input_port())
    return hold


def _connect_actuation(builder, name, plant, instance, hold, feedback, effort_windows, effort_scale) -> None:
    """The servo's two torque parts into the plant: its two actuation ports
    (summed and clamped by MultibodyPlant), or, with the effort_saturation
    fault's windows, summed and clipped by an ``EffortLimit`` into the full
    port (the instance's, unconnected, is zero)."""
    if not effort_windows:
        builder.Connect(hold.get_output_port(), plant.get_actuation_input_port())
        builder.Connect(feedback.get_output_port(), plant.get_actuation_input_port(instance))
        return
    limit = builder.AddNamedSystem(f"{name}/effort_limit", EffortLimit(arm_model.joint_limits().effort,
                                                                       effort_windows, effort_scale))
    builder.Connect(hold.get_output_port(), limit.GetInputPort("feedforward"))
    builder.Connect(feedback.get_output_port(), limit.GetInputPort("feedback"))
    builder.Connect(limit.get_output_port(), plant.get_actuation_input_port())


def _check_times(tau, period, plant_step, fast_pole) -> tuple[float, float, float, float]:
    tau = positive_finite(tau, "ArmPlant: tau", unit="")
    period = positive_finite(period, "ArmPlant: period", unit="")
    plant_step = positive_finite(plant_step, "ArmPlant: plant_step", unit="")
    fast_pole = positive_finite(fast_pole, "ArmPlant: fast_pole", unit="")
    if plant_step > period * (1 + 1e-12):
        raise ValueError(f"ArmPlant: plant_step ({plant_step!r} s) must be <= period ({period!r} s)")
    if fast_pole * tau <= 2.0:
        raise ValueError(
            "ArmPlant: fast_pole * tau must be > 2 (the fast pole must be faster than the "
            f"dominant one), got fast_pole={fast_pole!r}, tau={tau!r}"
        )
    return tau, period, plant_step, fast_pole


def add_arm_plant(
    builder: DiagramBuilder,
    tau: float = DEFAULT_TAU,
    period: float = DEFAULT_SERVO_PERIOD,
    plant_step: float = 0.001,
    initial_q=None,
    fast_pole: float = 150.0,
    gravity_compensation: bool = True,
    effort_saturation: bool = True,
    name: str = "plant",
    effort_windows=(), effort_scale: float = 1.0,
) -> ArmPlantPorts:
    """Add the arm behind a PD position servo to ``builder``; see the module docstring.

    Args:
        tau: target lag time constant in seconds (> 0): the steady lag on a
            ramp; the dominant pole of each joint is ``1/(tau - 1/fast_pole)``.
        period: servo period h in seconds (> 0): the command (and the gravity
            feed-forward) is sampled every h.
        plant_step: MultibodyPlant time step in seconds, 0 < plant_step <= period.
        initial_q: initial joint positions (6,), rad, within the joint limits;
            default ``HOME_Q``. The arm starts at rest there, holding it.
        fast_pole: the fast closed-loop pole p in 1/s; needs p * tau > 2.
        gravity_compensation: add the gravity feed-forward ``g(q)``.
        effort_saturation: keep the URDF effort limits in the plant (the plant
            clamps the servo torque to them); False removes them.
        name: prefix of the leaves' names.
        effort_windows, effort_scale: the ``effort_saturation`` fault: only
            ``effort_scale`` of the effort limits in each ``(t_start, t_end)``.
    """
    tau, period, plant_step, fast_pole = _check_times(tau, period, plant_step, fast_pole)
    n = arm_model.NUM_JOINTS
    limits = arm_model.joint_limits()
    q0 = check_q("ArmPlant: initial_q", arm_model.HOME_Q if initial_q is None else initial_q, limits)
    plant, instance = _add_multibody_arm(builder, name, plant_step, effort_saturation, q0)
    scratch = plant.CreateDefaultContext()
    plant.SetPositions(scratch, np.asarray(arm_model.HOME_Q))
    servo = design_servo(plant.CalcMassMatrix(scratch), tau, period, plant_step, fast_pole, q0,
                         gravity_compensation, effort_saturation)

    # The servo clamps its target to the joint position limits (TAMSI does
    # not enforce them; see module docstring). Evaluated only when the hold
    # samples, so it costs nothing per plant step.
    target = builder.AddNamedSystem(f"{name}/target_limits", Saturation(limits.lower, limits.upper))
    hold = _add_hold(builder, name, plant, target, servo)

    def hold_state(plant_context, q) -> np.ndarray:
        """Hold state that keeps the arm at rest at q: [q] or [q; g(q)]."""
        if not servo.gravity_compensation:
            return q.copy()
        plant.SetPositions(plant_context, q)
        return np.concatenate([q, -plant.CalcGravityGeneralizedForces(plant_context)])

    hold.configure_default_state(hold_state(scratch, q0))

    # Feedback part -Kp q - Kd v on the plant state [q; v]. The two parts
    # of u go to the plant's two actuation ports (the full one and the
    # arm's model-instance one), which MultibodyPlant adds before clamping
    # the sum to the effort limits: the same u = (Kp y_h + g_h) + (-Kp q -
    # Kd v) an Adder would form, one leaf fewer on every plant step.
    feedback = builder.AddNamedSystem(f"{name}/pd_feedback", MatrixGain(-np.hstack([np.diag(servo.kp),
                                                                                    np.diag(servo.kd)])))
    builder.Connect(plant.get_state_output_port(), feedback.get_input_port())
    _connect_actuation(builder, name, plant, instance, hold, feedback, effort_windows, effort_scale)

    qv = builder.AddNamedSystem(f"{name}/split", split([n, n], ["q", "v"]))
    builder.Connect(plant.get_state_output_port(), qv.get_input_port())

    def set_initial_q(root_context, q) -> None:
        """Put the arm at rest at ``q`` in ``root_context`` and make the servo
        hold ``q`` (so it does not jump)."""
        q = check_q("ArmPlant.set_initial_q: q", q, limits)
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        plant.SetPositions(plant_context, q)
        plant.SetVelocities(plant_context, np.zeros(n))
        hold.GetMyMutableContextFromRoot(root_context).SetDiscreteState(hold_state(plant_context, q))

    return ArmPlantPorts(command=target.get_input_port(), q=qv.GetOutputPort("q"), v=qv.GetOutputPort("v"),
                         q_read=qv.GetOutputPort("q"), num_joints=n, set_initial_q=set_initial_q,
                         plant=plant, servo=servo)
