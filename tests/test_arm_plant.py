"""ArmPlant and the arm model: the URDF, its inertias, the servo's ports and
its time responses (rest, steps, ramps, limits)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, RevoluteJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from _stage_diagram import stage_diagram
from rtvla.analysis.step_response import fit_first_order
from rtvla.models import arm
from rtvla.systems.plant.arm_plant import add_arm_plant

TAU = 0.15
N = arm.NUM_JOINTS
HOME = np.array(arm.HOME_Q)
VELOCITY_LIMITS = np.array([3.14, 3.14, 3.14, 6.28, 6.28, 6.28])  # DESIGN section 5
EFFORT_LIMITS = np.array([18.0, 18.0, 18.0, 3.0, 3.0, 3.0])


def _arm_plant(time_step=0.0):
    plant = MultibodyPlant(time_step)
    instance = arm.add_arm(plant)
    plant.Finalize()
    return plant, instance


def _simulate(source, duration, q_start=HOME, **arm_args):
    """Run the arm plant (``add_arm_plant(**arm_args)``) driven by `source`;
    return (t, q, v, command) logged every 1 ms."""
    builder = DiagramBuilder()
    plant = add_arm_plant(builder, **arm_args)
    src = builder.AddSystem(source)
    builder.Connect(src.get_output_port(), plant.command)
    log_q = LogVectorOutput(plant.q, builder, 0.001)
    log_v = LogVectorOutput(plant.v, builder, 0.001)
    log_y = LogVectorOutput(src.get_output_port(), builder, 0.001)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.set_initial_q(context, q_start)
    simulator.AdvanceTo(duration)
    lq, lv, ly = (log.FindLog(context) for log in (log_q, log_v, log_y))
    return lq.sample_times(), lq.data(), lv.data(), ly.data()


# --- the URDF and arm.py ------------------------------------------------------


def test_urdf_is_self_contained():
    text = arm.ARM_URDF.read_text()
    assert arm.ARM_URDF.is_file()
    assert "package://" not in text and "http" not in text.replace("http://drake.mit.edu", "")
    assert "<mesh" not in text


def test_urdf_loads_with_six_actuated_revolute_joints():
    plant, instance = _arm_plant(0.001)
    assert plant.num_positions() == N and plant.num_velocities() == N
    assert plant.num_actuators() == N
    np.testing.assert_array_equal(plant.MakeActuationMatrix(), np.eye(N))
    for i, name in enumerate(arm.JOINT_NAMES):
        joint = plant.GetJointByName(name, instance)
        assert isinstance(joint, RevoluteJoint)
        assert joint.position_start() == i and joint.velocity_start() == i
        assert joint.velocity_upper_limits()[0] == pytest.approx(VELOCITY_LIMITS[i])
        assert joint.velocity_lower_limits()[0] == pytest.approx(-VELOCITY_LIMITS[i])
    actuated = {plant.get_joint_actuator(a).joint().name(): plant.get_joint_actuator(a).effort_limit()
                for a in plant.GetJointActuatorIndices(instance)}
    assert actuated == dict(zip(arm.JOINT_NAMES, EFFORT_LIMITS))
    assert plant.HasFrameNamed(arm.TOOL_FRAME, instance)


def test_joint_limits_read_from_urdf():
    limits = arm.joint_limits()
    assert dataclasses.is_dataclass(limits)
    with pytest.raises(dataclasses.FrozenInstanceError):
        limits.lower = np.zeros(N)
    for a in (limits.lower, limits.upper, limits.velocity, limits.effort):
        assert isinstance(a, np.ndarray) and a.shape == (N,)
    np.testing.assert_allclose(limits.velocity, VELOCITY_LIMITS)
    np.testing.assert_allclose(limits.effort, EFFORT_LIMITS)
    plant, _ = _arm_plant()
    np.testing.assert_array_equal(limits.lower, plant.GetPositionLowerLimits())
    np.testing.assert_array_equal(limits.upper, plant.GetPositionUpperLimits())
    assert np.all(limits.lower < 0) and np.all(limits.upper > 0)
    assert np.all(HOME > limits.lower + 0.1) and np.all(HOME < limits.upper - 0.1)


def test_inertias_are_physically_valid_and_arm_is_airbot_sized():
    plant, instance = _arm_plant()
    context = plant.CreateDefaultContext()
    total = 0.0
    for b in plant.GetBodyIndices(instance):
        body = plant.get_body(b)
        if body.name() == arm.TOOL_FRAME:  # massless frame welded to link6
            continue
        inertia = body.CalcSpatialInertiaInBodyFrame(context)
        assert inertia.IsPhysicallyValid(), body.name()
        mass = inertia.get_mass()
        assert mass > 0, body.name()
        total += mass
        # Rotational inertia about the centre of mass: positive definite and
        # principal moments satisfying the triangle inequality.
        about_com = inertia.Shift(inertia.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        np.testing.assert_allclose(about_com, about_com.T)
        moments = np.sort(np.linalg.eigvalsh(about_com))
        assert moments[0] > 0, body.name()
        assert moments[0] + moments[1] >= moments[2] * (1 - 1e-12), body.name()
    assert total == pytest.approx(3.5, abs=0.05)
    # Reach: the flange is 0.63 m from the shoulder axis when stretched.
    plant.SetPositions(context, np.zeros(N))
    shoulder = plant.GetFrameByName("link2", instance).CalcPoseInWorld(context).translation()
    tool = plant.GetFrameByName(arm.TOOL_FRAME, instance).CalcPoseInWorld(context).translation()
    assert np.linalg.norm(tool - shoulder) == pytest.approx(0.63, abs=0.01)


def test_home_pose_is_not_singular():
    plant, instance = _arm_plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, HOME)
    tool = plant.GetFrameByName(arm.TOOL_FRAME, instance)
    jac = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, tool, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    singular_values = np.linalg.svd(jac, compute_uv=False)
    assert singular_values.min() > 1e-2 * singular_values.max()


def test_add_arm_rejects_a_finalized_plant():
    plant, _ = _arm_plant()
    with pytest.raises(ValueError, match="finalized"):
        arm.add_arm(plant)


def test_plant_itself_clamps_actuation_to_effort_limits():
    """Drake >= 1.51 clamps actuation to the effort limits in the plant; the
    ArmPlant relies on it (no Saturation of its own)."""
    for time_step in (0.001, 0.0):
        plant = MultibodyPlant(time_step)
        instance = arm.add_arm(plant)
        plant.set_gravity_enabled(instance, False)
        if time_step:
            plant.SetUseSampledOutputPorts(False)  # live outputs, as in ArmPlant
        plant.Finalize()
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, HOME)
        plant.get_actuation_input_port().FixValue(context, -10 * EFFORT_LIMITS)
        np.testing.assert_allclose(plant.get_net_actuation_output_port().Eval(context), -EFFORT_LIMITS)
        # ... and the dynamics see the clamped torque: M vdot = u (at rest, no gravity).
        mass_matrix = plant.CalcMassMatrix(context)
        if time_step:
            plant.ExecuteForcedEvents(context)
            vdot = plant.GetVelocities(context) / time_step
        else:
            vdot = plant.EvalTimeDerivatives(context).get_vector().CopyToVector()[N:]
        np.testing.assert_allclose(mass_matrix @ vdot, -EFFORT_LIMITS, rtol=1e-9)


# --- ArmPlant structure ---------------------------------------------------------


def test_ports_attributes_and_feedthrough():
    plant, ports = stage_diagram(add_arm_plant)
    servo = ports.servo
    assert plant.num_input_ports() == 1 and plant.num_output_ports() == 2
    assert plant.get_input_port(0).get_name() == "command"
    assert plant.GetInputPort("command").size() == N
    assert plant.get_output_port(0).get_name() == "q" and plant.get_output_port(1).get_name() == "v"
    assert plant.GetOutputPort("q").size() == N and plant.GetOutputPort("v").size() == N
    assert not plant.HasDirectFeedthrough(0, 0)
    assert not plant.HasDirectFeedthrough(0, 1)
    assert not plant.HasAnyDirectFeedthrough()
    assert ports.num_joints == N
    assert (servo.tau, servo.period, servo.plant_step) == (0.15, 0.004, 0.001)
    np.testing.assert_array_equal(servo.initial_q, HOME)
    assert isinstance(ports.plant, MultibodyPlant) and ports.plant.time_step() == 0.001
    assert servo.kp.shape == (N,) and servo.kd.shape == (N,)
    assert np.all(servo.kp > 0) and np.all(servo.kd > 0)
    # kd/kp is the ramp lag tau; per-joint explicit step number far below 2.
    np.testing.assert_allclose(servo.kd / servo.kp, TAU)
    assert np.all(servo.plant_step * servo.kd / servo.nominal_inertia < 0.2)
    assert servo.discrete_spectral_radius < 1.0
    # no continuous state: the Simulator needs no integrator
    assert plant.CreateDefaultContext().num_continuous_states() == 0


def test_default_context_starts_at_rest_at_initial_q():
    q1 = HOME + np.array([0.1, -0.1, 0.1, 0.2, -0.2, 0.3])
    plant, _ = stage_diagram(add_arm_plant, initial_q=q1)
    context = plant.CreateDefaultContext()
    np.testing.assert_array_equal(plant.GetOutputPort("q").Eval(context), q1)
    np.testing.assert_array_equal(plant.GetOutputPort("v").Eval(context), np.zeros(N))
    # Without set_initial_q the held target is already q1: the arm holds still.
    builder = DiagramBuilder()
    ports = add_arm_plant(builder, initial_q=q1)
    src = builder.AddSystem(ConstantVectorSource(q1))
    builder.Connect(src.get_output_port(), ports.command)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.5)
    q = ports.q.Eval(ports.q.get_system().GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(q, q1, atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(tau=0.0), "tau"),
        (dict(tau=float("nan")), "tau"),
        (dict(period=-1.0), "period"),
        (dict(plant_step=0.0), "plant_step"),
        (dict(plant_step=0.01), "plant_step"),
        (dict(fast_pole=10.0), "fast_pole"),
        (dict(initial_q=np.zeros(5)), "initial_q"),
        (dict(initial_q=np.full(N, 4.0)), "initial_q"),
    ],
)
def test_bad_arguments_raise(kwargs, word):
    with pytest.raises(ValueError, match=word):
        add_arm_plant(DiagramBuilder(), **kwargs)


# --- time responses ---------------------------------------------------------------


def test_rest_at_home_with_gravity_compensation():
    t, q, v, _ = _simulate(ConstantVectorSource(HOME), 1.0)
    assert t[-1] == pytest.approx(1.0)
    assert np.abs(q - HOME[:, None]).max() < 1e-4
    assert np.abs(v).max() < 1e-3


def test_without_gravity_compensation_the_arm_sags():
    t, q, _, _ = _simulate(ConstantVectorSource(HOME), 1.0, gravity_compensation=False)
    assert np.abs(q[:, -1] - HOME).max() > 1e-2


def test_set_initial_q_resets_the_held_target():
    """Simulate, then move the arm with set_initial_q: it must not jump back."""
    q1 = HOME + 0.2
    builder = DiagramBuilder()
    plant = add_arm_plant(builder)
    src = builder.AddSystem(ConstantVectorSource(q1))
    builder.Connect(src.get_output_port(), plant.command)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(0.2)  # arm moving from HOME towards q1
    plant.set_initial_q(context, q1)
    q = plant.q.Eval(plant.q.get_system().GetMyContextFromRoot(context))
    np.testing.assert_array_equal(q, q1)
    simulator.AdvanceTo(0.4)
    q = plant.q.Eval(plant.q.get_system().GetMyContextFromRoot(context))
    np.testing.assert_allclose(q, q1, atol=1e-4)
    with pytest.raises(ValueError, match="q"):
        plant.set_initial_q(context, np.zeros(3))


@pytest.mark.parametrize("joint", range(N))
def test_small_step_fits_a_first_order_lag(joint):
    target = HOME.copy()
    target[joint] += 0.05
    t, q, _, _ = _simulate(ConstantVectorSource(target), 1.5)
    fit = fit_first_order(t, q[joint], 0.0, HOME[joint], target[joint])
    assert fit.tau == pytest.approx(TAU, rel=0.10)
    assert 0.0 <= fit.dead_time < 0.015
    assert fit.rms_residual < 0.01 * 0.05
    assert abs(q[joint, -1] - target[joint]) < 1e-4


@pytest.mark.parametrize("joint", range(N))
def test_ramp_lag_is_tau(joint):
    speed, duration = 0.5, 1.2
    rate = np.zeros(N)
    rate[joint] = speed
    ramp = PiecewisePolynomial.FirstOrderHold([0.0, duration], np.column_stack([HOME, HOME + rate * duration]))
    t, q, v, y = _simulate(TrajectorySource(ramp), duration)
    steady = t >= 0.7  # > 4 tau after the start
    lag = np.mean(y[joint, steady] - q[joint, steady]) / speed
    assert lag == pytest.approx(TAU, rel=0.10)
    np.testing.assert_allclose(v[joint, steady], speed, rtol=0.02)


def test_effort_saturation_limits_the_applied_torque():
    """A large step saturates joint 2 at 18 N m, unless saturation is disabled."""
    target = HOME.copy()
    target[1] -= 0.5
    peaks = {}
    for saturate in (True, False):
        builder = DiagramBuilder()
        plant = add_arm_plant(builder, effort_saturation=saturate)
        src = builder.AddSystem(ConstantVectorSource(target))
        builder.Connect(src.get_output_port(), plant.command)
        simulator = Simulator(builder.Build())
        mbp_context = plant.plant.GetMyContextFromRoot(simulator.get_context())
        peak = np.zeros(N)
        for k in range(1, 50):
            simulator.AdvanceTo(k * 0.001)
            applied = plant.plant.get_net_actuation_output_port().Eval(mbp_context)
            peak = np.maximum(peak, np.abs(applied))
        peaks[saturate] = peak
    assert np.all(peaks[True] <= EFFORT_LIMITS + 1e-9)
    assert peaks[True][1] == pytest.approx(18.0)
    assert peaks[False][1] > 50.0


def test_target_is_clamped_to_position_limits():
    upper = arm.joint_limits().upper
    target = HOME.copy()
    target[1] = upper[1] + 0.3  # joint2 upper limit is 0.2 rad
    t, q, _, _ = _simulate(ConstantVectorSource(target), 2.0)
    assert q[1].max() <= upper[1] + 1e-3
    assert q[1, -1] == pytest.approx(upper[1], abs=1e-3)


# --- built into the caller's diagram --------------------------------------------


def test_its_leaves_join_the_callers_diagram():
    """The leaves are the caller's, named "<name>/<element>"; no nested diagram."""
    builder = DiagramBuilder()
    plant = add_arm_plant(builder, name="arm")
    src = builder.AddSystem(ConstantVectorSource(HOME))
    builder.Connect(src.get_output_port(), plant.command)
    diagram = builder.Build()
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"arm/plant", "arm/hold", "arm/pd_feedback", "arm/split"} <= names
    assert all(type(s).__name__ != "Diagram" for s in diagram.GetSystems())
    context = diagram.CreateDefaultContext()
    q1 = HOME + 0.1
    plant.set_initial_q(context, q1)
    # A port is evaluated in the context of the leaf that owns it.
    np.testing.assert_array_equal(plant.q.Eval(plant.q.get_system().GetMyContextFromRoot(context)), q1)


def test_outputs_depend_on_the_state_not_on_time():
    """q and v change only when the plant steps: a change of time alone must
    not invalidate them (a Multiplexer or Demultiplexer in their path would,
    and so would everything downstream, on every 1 ms step)."""
    builder = DiagramBuilder()
    plant = add_arm_plant(builder, name="arm")
    src = builder.AddSystem(ConstantVectorSource(HOME))
    builder.Connect(src.get_output_port(), plant.command)
    context = builder.Build().CreateDefaultContext()
    ports = [plant.q, plant.v]
    for port in ports:
        port.Eval(port.get_system().GetMyContextFromRoot(context))
    context.SetTime(context.get_time() + 1e-4)
    for port in ports:
        assert not port.cache_entry().is_out_of_date(port.get_system().GetMyContextFromRoot(context)), port.get_name()
