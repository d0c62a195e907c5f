"""The arm's PD position servo: its gains and the stability of its explicit step.

``rtvla.systems.plant.arm_plant`` builds the servo in Drake; this is its
design, from the arm's mass matrix at ``HOME_Q``.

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
limit of 2; ``design_servo`` also computes the spectral radius of the
linearised discrete closed loop (full, coupled mass matrix at ``HOME_Q``,
symplectic Euler as the plant steps; 0.9933 ~= exp(-plant_step/T1) with the
defaults) and raises if it is not < 1.

"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArmServo:
    """The PD servo of ``add_arm_plant`` (see the module docstring).

    Attributes:
        tau, period, plant_step, fast_pole: as given (s, s, s, 1/s).
        initial_q: (6,) the rest pose of a default context, rad.
        gravity_compensation, effort_saturation: as given.
        kp, kd: (6,) PD gains, N m/rad and N m s/rad.
        nominal_inertia: (6,) diagonal of M(HOME_Q) used for the gains, kg m^2.
        dominant_time_constant: T1 = tau - 1/fast_pole, s.
        discrete_spectral_radius: of the linearised discrete closed loop.
    """

    tau: float
    period: float
    plant_step: float
    fast_pole: float
    initial_q: np.ndarray
    gravity_compensation: bool
    effort_saturation: bool
    kp: np.ndarray
    kd: np.ndarray
    nominal_inertia: np.ndarray
    dominant_time_constant: float
    discrete_spectral_radius: float


def spectral_radius(mass_matrix, kp, kd, h) -> float:
    """Linearised discrete closed loop (symplectic Euler, as the plant steps):
    v+ = v + h M^-1 (-Kp q - Kd v), q+ = q + h v+."""
    n = kp.size
    minv = np.linalg.inv(mass_matrix)
    a_v = np.hstack([-h * minv @ np.diag(kp), np.eye(n) - h * minv @ np.diag(kd)])
    a_q = np.hstack([np.eye(n), np.zeros((n, n))]) + h * a_v
    return float(np.max(np.abs(np.linalg.eigvals(np.vstack([a_q, a_v])))))


def design_servo(mass_matrix, tau, period, plant_step, fast_pole, initial_q, gravity_compensation,
                 effort_saturation) -> ArmServo:
    """Gains from the nominal diagonal of ``mass_matrix`` (M(HOME_Q)); a
    ValueError if the explicit PD step is unstable."""
    nominal_inertia = np.diag(mass_matrix).copy()
    t1 = tau - 1.0 / fast_pole
    kp = nominal_inertia * fast_pole / t1
    kd = nominal_inertia * (1.0 / t1 + fast_pole)
    radius = spectral_radius(mass_matrix, kp, kd, plant_step)
    if not radius < 1.0:
        raise ValueError(
            f"ArmPlant: the explicit PD step is unstable (spectral radius "
            f"{radius:.4f}); reduce plant_step or fast_pole"
        )
    return ArmServo(tau, period, plant_step, fast_pole, np.array(initial_q, dtype=float), bool(gravity_compensation),
                    bool(effort_saturation), kp, kd, nominal_inertia, t1, radius)
