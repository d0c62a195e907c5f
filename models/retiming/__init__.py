r"""Retiming: new step durations for a chunk's waypoints; the path is untouched.

A chunk is ``H`` waypoints ``s_0 .. s_{H-1}`` (an (H, n) array of joint
positions) and ``m = H - 1`` steps; step ``i`` runs from ``s_i`` to
``s_{i+1}`` and lasts ``dt_i``. Every method here returns a ``Retiming``: the
(m,) step durations, with the waypoints exactly as given. Only time changes
(paper, section 4.1), so real-time chunking's prefix matching is unaffected.
The retimed trajectory is the first-order hold through the waypoints at the
new times (``Retiming.trajectory``), which is how ``ChunkExecutor`` resamples
a ``TimedChunk`` onto its servo grid (``linear_resample``, in ``resample``;
``Retiming.resample`` does the same).

The inputs are the waypoints, the per-step *reference* durations
``dt_ref = dt_demo / speed_factors`` (``reference_durations``), and the
limits (``RetimingLimits``). Notation in the methods' modules:
``d_i = s_{i+1} - s_i`` (rad), ``z_i = 1 / dt_i``, ``v_i = d_i / dt_i`` the
step's joint velocity.

Methods (``METHODS``, name -> class; ``make_method(name, limits, **options)``
makes one; a method object is called as ``method(waypoints, dt_demo,
speed_factors)`` or ``method.retime(waypoints, dt_ref)``; each object caches
its own solvers, so give every user its own), one module each:

- ``uniform`` (``UniformSqueeze``): the baseline, ``dt_i = dt_ref_i``;
- ``paper_qp`` (``PaperQp``): the paper's QP over ``z``, as written;
- ``accel_sqp`` (``AccelSqp``): least squared true joint acceleration and
  jerk, by sequential convex QPs;
- ``toppra`` (``ToppraTimeOptimal``): Drake's time-optimal parameterisation,
  the reference for how short a chunk can be.

The QPs are solved by a ``QpBackend`` (``qp_backends``: ``OsqpBackend``, and
``DrakeBackend`` to check it).

Bad input is a ``RetimingError`` (a ``ValueError``) naming the field, entry,
step or joint (and a QP solver that gives no answer, a ``SolverFailedError``):
a chunk with fewer than 2 waypoints, a NaN or inf anywhere, a non-positive
reference duration, limits of the wrong size. Infeasible limits for a chunk
-- a step so long that ``v_max`` needs more than ``dt_max`` for it -- are an
``InfeasibleRetimingError`` naming the step and joint. No method returns a
NaN. A chunk whose steps have zero length (a repeated waypoint, a chunk at
rest) is fine: such a step has no velocity limit and keeps its reference
duration (``uniform``, the QPs, within the ``dt`` bounds) or runs at
``dt_min`` (``toppra``). With ``keep_duration``, if the reference total lies
outside ``[sum dt_lo, sum dt_hi]`` (e.g. a speed factor beyond ``dt_min``),
the nearest feasible total is kept instead and ``Retiming.note`` says so.
"""

from rtvla.models.retiming.accel_sqp import AccelSqp
from rtvla.models.retiming.base import RetimingMethod
from rtvla.models.retiming.chunk import check_chunk, reference_durations
from rtvla.models.retiming.errors import InfeasibleRetimingError, RetimingError, SolverFailedError
from rtvla.models.retiming.limits import DEFAULT_A_MAX, DEFAULT_V_MAX, RetimingLimits
from rtvla.models.retiming.paper_qp import PaperQp
from rtvla.models.retiming.qp_backends import DrakeBackend, OsqpBackend, QpBackend, QpSolution
from rtvla.models.retiming.registry import METHODS, make_method
from rtvla.models.retiming.resample import linear_resample
from rtvla.models.retiming.result import Retiming, path_derivatives
from rtvla.models.retiming.toppra import ToppraTimeOptimal
from rtvla.models.retiming.uniform import UniformSqueeze, uniform_squeeze

__all__ = [
    "METHODS", "make_method", "RetimingMethod",
    "UniformSqueeze", "uniform_squeeze", "PaperQp", "AccelSqp", "ToppraTimeOptimal",
    "RetimingLimits", "DEFAULT_V_MAX", "DEFAULT_A_MAX",
    "Retiming", "path_derivatives", "linear_resample", "reference_durations", "check_chunk",
    "QpBackend", "QpSolution", "OsqpBackend", "DrakeBackend",
    "RetimingError", "InfeasibleRetimingError", "SolverFailedError",
]
