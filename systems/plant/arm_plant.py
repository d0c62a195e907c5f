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

*Gains.* One joint alone, gravity compensated, is ``m s^2 + Kd s + Kp``. Its
poles are placed at ``-1/T1`` (slow, dominant) and ``-p`` (``p = fast_pole``)::

    Kd = m (1/T1 + p),   Kp = m p / T1,   T1 = tau - 1/p

with ``m`` the *nominal* diagonal of the mass matrix at ``HOME_Q`` (reflected
rotor inertia included); the true inertia changes with the pose and couples
the joints. ``T1 = tau - 1/p`` rather than ``T1 = tau`` makes the *first
moment* of the response exactly ``tau``: the steady lag on a ramp is
``Kd/Kp = T1 + 1/p = tau``, as for the first-order model, and
``G(s) = 1 - tau s + O(s^2)`` matches ``1/(1 + tau s)`` to first order in
``s``, which is what matters to an MPC predicting smooth commands. The price:
a step response fitted with a first-order-plus-dead-time model gives
``tau_fit ~= T1`` and a dead time ``~= T1 ln(p T1 / (p T1 - 1)) ~= 1/p``.
Defaults (``tau = 0.15 s``, ``p = 150 /s``): ``T1 = 0.1433 s``; measured per
joint (0.05 rad steps from HOME_Q, one joint at a time) ``tau_fit`` =
0.1443 s (-3.8 %), dead time 6.3 ms; ramp lag at 0.5 rad/s 0.152 s (+1.5 %:
``tau`` plus about ``period/2`` of hold delay; ``LagPlant``, measured the
same way, gives 0.150 s because its output leads by its update convention).
Putting the slow pole at ``-1/tau`` instead would give an exact step ``tau``
but a ramp lag of ``tau + 1/p`` (+4.4 %).

At the slow time scale the inertia is negligible against the damping
(``Kd v ~= Kp (y - q)``), so the dominant pole ``~= Kp/Kd = 1/tau`` whatever
the true (pose-dependent, coupled) mass matrix is: the lag is robust to the
nominal-inertia approximation, only the fast pole moves. Coupling shows when
several joints move at once: a 0.05 rad step on all joints together fits
tau 0.131 s on joint 4 (the forearm roll, pushed by joint 1 through M[0, 3]).

*Discrete stability.* The PD torque is computed from the state at the start
of each plant step (explicit). Per joint ``plant_step * Kd / m =
plant_step (1/T1 + p) = 0.157`` with the defaults, far below the explicit
limit of 2; the constructor also computes the spectral radius of the
linearised discrete closed loop (full, coupled mass matrix at ``HOME_Q``,
symplectic Euler as the plant steps; 0.9933 ~= exp(-plant_step/T1) with the
defaults) and raises if it is not < 1.

*Gravity feed-forward.* ``g`` comes from Drake's ``InverseDynamics`` in
``kGravityCompensation`` mode, sampled with the command every ``period`` (as
the host side of a position servo sends it), not every plant step:
evaluated every 1 ms step it costs ~10 us per step (it redoes the kinematics
on its own context). The error is ``dg/dq * v * period``, below 0.1 N m at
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
SceneGraph, no contact, TAMSI solver and unsampled output ports. Per 1 ms
step, bare plant with constant actuation: TAMSI 19.8 us, SAP ~27 us (more
with limit constraints active); sampled output ports add ~10 us (an
unrestricted update with a snapshot needed only by force outputs, which we do
not export). A ``PidController`` would add ~10 us per step more: its
integral state is continuous, so the Simulator must run its (RK3) integrator
between the discrete events, even with ``ki = 0``; the PD here is a
stateless ``MatrixGain``.

Cost (pydrake 1.51.1, one core of the dev VM, ``ArmPlant`` alone driven by a
``ConstantVectorSource``): ~29 us per 1 ms plant step as its own diagram
(25 us without gravity compensation), ~28 us built into the caller's
(``builder=``, no nested diagram), i.e. ~35x real time; of that the bare
plant step is ~20 us. Everything between the plant and its ports is chosen for the
per-step cost, since the whole diagram is stepped every ``plant_step``: the
``q`` / ``v`` split is a ``Selector`` (a ``Demultiplexer``'s outputs depend on
time, so each step would invalidate them and everything downstream), and so
is the hold's sample of ``[target, g]``; see ``rtvla.systems.stage_wiring``.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant
from pydrake.systems.controllers import InverseDynamics

from pydrake.systems.primitives import LinearSystem, MatrixGain, Saturation

from rtvla.systems.stage_wiring import concatenate, split, stage_builder
from rtvla.systems.primitive_diagram import PrimitiveDiagram

from rtvla.models import arm as arm_model
from rtvla.models.arguments import positive_finite
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU


class ArmPlant(PrimitiveDiagram):
    """The arm behind a PD position servo; see the module docstring.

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
        builder, name: build the stage's leaves straight into this
            ``DiagramBuilder`` as ``"<name>/<element>"`` instead of a diagram of
            its own (see ``rtvla.systems.stage_wiring``: a nested diagram costs
            ~2 us per plant step); default: a standalone diagram.

    Attributes:
        num_joints, tau, period, plant_step, initial_q, fast_pole: as given.
        plant: the MultibodyPlant (finalized; a subsystem of this diagram).
        kp, kd: (6,) PD gains, N m/rad and N m s/rad.
        nominal_inertia: (6,) diagonal of M(HOME_Q) used for the gains, kg m^2.
        dominant_time_constant: T1 = tau - 1/fast_pole, s.
        discrete_spectral_radius: of the linearised discrete closed loop.
    """

    def __init__(
        self,
        tau: float = DEFAULT_TAU,
        period: float = DEFAULT_SERVO_PERIOD,
        plant_step: float = 0.001,
        initial_q=None,
        fast_pole: float = 150.0,
        gravity_compensation: bool = True,
        effort_saturation: bool = True,
        builder=None,
        name: str = "plant",
    ):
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
        n = arm_model.NUM_JOINTS
        limits = arm_model.joint_limits()
        q0 = self._check_q("ArmPlant: initial_q", arm_model.HOME_Q if initial_q is None else initial_q, limits)

        self.num_joints = n
        self.tau = tau
        self.period = period
        self.plant_step = plant_step
        self.fast_pole = fast_pole
        self.initial_q = q0.copy()
        self.gravity_compensation = bool(gravity_compensation)
        self.effort_saturation = bool(effort_saturation)
        self._limits = limits

        b = stage_builder(builder, name)
        plant = b.AddNamedSystem("plant", MultibodyPlant(plant_step))
        instance = arm_model.add_arm(plant)
        # No contact: TAMSI is the cheapest discrete solver; unsampled ports
        # make the step a plain discrete update (see module docstring).
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
        plant.SetUseSampledOutputPorts(False)
        # Effort limits: MultibodyPlant (Drake >= 1.51, drake#24115) clamps the
        # actuation input to each JointActuator's effort_limit in every mode,
        # so the URDF limits saturate the servo torque without a Saturation
        # system; to disable saturation the limits must be removed.
        if not self.effort_saturation:
            plant.RemoveAllJointActuatorEffortLimits()
        plant.Finalize()
        if not np.array_equal(plant.MakeActuationMatrix(), np.eye(n)):
            raise RuntimeError("ArmPlant: expected one actuator per joint, in joint order")
        plant.SetDefaultPositions(q0)
        self.plant = plant

        # Gains from the nominal diagonal of M(HOME_Q).
        scratch = plant.CreateDefaultContext()
        plant.SetPositions(scratch, np.asarray(arm_model.HOME_Q))
        mass_matrix = plant.CalcMassMatrix(scratch)
        self.nominal_inertia = np.diag(mass_matrix).copy()
        t1 = tau - 1.0 / fast_pole
        self.dominant_time_constant = t1
        self.kp = self.nominal_inertia * fast_pole / t1
        self.kd = self.nominal_inertia * (1.0 / t1 + fast_pole)
        self.discrete_spectral_radius = self._spectral_radius(mass_matrix)
        if not self.discrete_spectral_radius < 1.0:
            raise ValueError(
                f"ArmPlant: the explicit PD step is unstable (spectral radius "
                f"{self.discrete_spectral_radius:.4f}); reduce plant_step or fast_pole"
            )

        # Sample-and-hold of the command (and of the gravity torque), every
        # `period`. A discrete LinearSystem x[k+1] = u[k], y = C x behaves as a
        # ZeroOrderHold (samples at t = k*period, no feedthrough, reads its
        # input only at its updates) but, unlike ZeroOrderHold, has a
        # configurable default state, so a default context starts at rest at
        # initial_q instead of holding a zero target for the first period.
        kp, kd = np.diag(self.kp), np.diag(self.kd)
        # The servo clamps its target to the joint position limits (TAMSI does
        # not enforce them; see module docstring). Evaluated only when the hold
        # samples, so it costs nothing per plant step.
        target = b.AddNamedSystem("target_limits", Saturation(limits.lower, limits.upper))
        b.ExportInput(target.get_input_port(), "command")
        if self.gravity_compensation:
            gravity = b.AddNamedSystem(
                "gravity_compensation",
                InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation),
            )
            b.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
            sample = b.AddNamedSystem("sample", concatenate([n, n]))
            b.Connect(target.get_output_port(), sample.get_input_port(0))
            b.Connect(gravity.get_output_port_generalized_force(), sample.get_input_port(1))
            # state [y_h; g_h]; output Kp y_h + g_h (the feed-forward part of u)
            hold = LinearSystem(
                np.zeros((2 * n, 2 * n)), np.eye(2 * n), np.hstack([kp, np.eye(n)]), np.zeros((n, 2 * n)), period
            )
            hold = b.AddNamedSystem("hold", hold)
            b.Connect(sample.get_output_port(), hold.get_input_port())
        else:
            hold = b.AddNamedSystem(
                "hold", LinearSystem(np.zeros((n, n)), np.eye(n), kp, np.zeros((n, n)), period)
            )
            b.Connect(target.get_output_port(), hold.get_input_port())
        self._hold = hold
        hold.configure_default_state(self._hold_state(scratch, q0))

        # Feedback part -Kp q - Kd v on the plant state [q; v]. The two parts
        # of u go to the plant's two actuation ports (the full one and the
        # arm's model-instance one), which MultibodyPlant adds before clamping
        # the sum to the effort limits: the same u = (Kp y_h + g_h) + (-Kp q -
        # Kd v) an Adder would form, one leaf fewer on every plant step.
        feedback = b.AddNamedSystem("pd_feedback", MatrixGain(-np.hstack([kp, kd])))
        b.Connect(plant.get_state_output_port(), feedback.get_input_port())
        b.Connect(hold.get_output_port(), plant.get_actuation_input_port())
        b.Connect(feedback.get_output_port(), plant.get_actuation_input_port(instance))

        qv = b.AddNamedSystem("split", split([n, n], ["q", "v"]))
        b.Connect(plant.get_state_output_port(), qv.get_input_port())
        b.ExportOutput(qv.GetOutputPort("q"), "q")
        b.ExportOutput(qv.GetOutputPort("v"), "v")
        self._finish(b, "arm_plant")

    @staticmethod
    def _check_q(what: str, q, limits) -> np.ndarray:
        q = np.array(q, dtype=float)
        n = arm_model.NUM_JOINTS
        if q.shape != (n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{what} must be {n} finite values, got {q!r}")
        if np.any(q < limits.lower) or np.any(q > limits.upper):
            raise ValueError(f"{what} must be within the joint limits [{limits.lower}, {limits.upper}], got {q!r}")
        return q

    def _hold_state(self, plant_context, q) -> np.ndarray:
        """Hold state that keeps the arm at rest at q: [q] or [q; g(q)]."""
        if not self.gravity_compensation:
            return q.copy()
        self.plant.SetPositions(plant_context, q)
        return np.concatenate([q, -self.plant.CalcGravityGeneralizedForces(plant_context)])

    def _spectral_radius(self, mass_matrix) -> float:
        """Linearised discrete closed loop (symplectic Euler, as the plant steps):
        v+ = v + h M^-1 (-Kp q - Kd v), q+ = q + h v+."""
        n, h = self.num_joints, self.plant_step
        minv = np.linalg.inv(mass_matrix)
        a_v = np.hstack([-h * minv @ np.diag(self.kp), np.eye(n) - h * minv @ np.diag(self.kd)])
        a_q = np.hstack([np.eye(n), np.zeros((n, n))]) + h * a_v
        return float(np.max(np.abs(np.linalg.eigvals(np.vstack([a_q, a_v])))))

    def set_initial_q(self, context, q) -> None:
        """Put the arm at rest at ``q`` and make the servo hold ``q`` (so it does
        not jump); ``context`` is this plant's own context
        (``arm.GetMyMutableContextFromRoot(root_context)``)."""
        q = self._check_q("ArmPlant.set_initial_q: q", q, self._limits)
        plant_context = self.diagram.GetMutableSubsystemContext(self.plant, context)
        self.plant.SetPositions(plant_context, q)
        self.plant.SetVelocities(plant_context, np.zeros(self.num_joints))
        hold_state = self._hold_state(plant_context, q)
        self.diagram.GetMutableSubsystemContext(self._hold, context).SetDiscreteState(hold_state)
