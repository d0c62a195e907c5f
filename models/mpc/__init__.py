r"""The lag-compensating MPC (paper §4.2): its quadratic program, the controller and the solver back-ends.

One concept per file: ``problem`` (limits, weights, the condensed QP), ``controller``
(the per-tick policy: solve, relax, fall back, project; ``CODE_*``, ``safe_step``)
and one file per back-end: ``dense`` (the numpy active-set method) with its C
kernel (``c_kernel``, source ``gi_kernel.c``), ``osqp_backend``, ``acados_backend``
(optional).

The problem
-----------
Per joint (the problem separates: nothing couples the joints), with the lag
model ``q_{k+1} = a q_k + (1 - a) y_k``, ``a = exp(-h / tau)``::

    min_{y_0..y_{N-1}}  sum_{k<N} [ (q_k - r_k)^2 + l_cmd (y_k - r_k)^2 + l_lag (y_k - q_k)^2
                                   + l_d (y_k - y_{k-1})^2 + l_dd (y_k - 2 y_{k-1} + y_{k-2})^2 ]
                        + l_f (q_N - r_N)^2
    s.t.   q_min <= y_k <= q_max                      (range)
           |y_k - q_k|                 <= d_max       (deviation)
           |y_k - y_{k-1}|             <= h v_max     (velocity)
           |y_k - 2 y_{k-1} + y_{k-2}| <= h^2 a_max   (acceleration)

``q`` is affine in ``y`` and ``q_0`` (``q = phi q_0 + G y``), so the problem
is *condensed*: a dense strictly convex QP in the ``N`` commands of one joint,
``min 1/2 y'Hy + g'y`` s.t. ``lo <= C y + Cp p <= hi``, whose data depend on
the tick only through the parameter vector (one per joint)::

    p = [q_0, y_{-1}, y_{-2}, r_0, ..., r_N]        (N + 4 values)

``H``, ``C`` and the maps ``g = Kg p``, ``Cp p`` depend only on ``(N,
weights, a)`` and are built once (``MpcProblem``); a tick costs a few small
matrix products. The range is imposed on ``y`` (as the paper writes it); since
``q_{k+1}`` is a convex combination of ``q_k`` and ``y_k``, ``q`` then stays in
range whenever ``q_0`` is. ``H`` is positive definite as long as one weight
besides the ``q - r`` term's is positive (``MpcWeights`` checks it:
``y_{N-1}`` acts on no ``q_k`` but ``q_N``), so the optimum is unique and
back-ends agree on it.

Constraint rows are four blocks of ``N`` (``RANGE, DEV, VEL, ACC``; row
``block * N + k``); the objective is exactly the paper's cost
(``rtvla.models.mpc.problem.MpcProblem.objective``).

Infeasibility and priority
--------------------------
The actuator limits (range, velocity, acceleration) are hard; the deviation
bound is the soft one. ``MpcController`` solves the full QP; a joint whose QP
is infeasible is solved again *without the deviation bound* (the ``l_lag``
term still penalises deviation); a joint that is still infeasible (its
previous commands cannot be brought inside the limits within the horizon) or
whose solve fails gets the *fallback*: one braking-aware, rate-limited step
towards a target (``safe_step``), which honours, in this priority order, the
range, the velocity limit, the acceleration limit and the deviation bound,
each as far as the ones before it allow. Every command, whatever path it took,
is finally projected onto that same priority set, so no command ever leaves
the range, and none violates a rate limit that could be honoured.

Back-ends
---------
One interface, ``solve(P, relax=None, which=None) -> (Y, status,
iterations)``, over ``n`` joints at once (``P`` is ``(n, N + 4)``; ``status``
per joint ``OK``, ``INFEASIBLE`` or ``FAILED``; ``relax`` drops the deviation
bound of some joints, ``which`` solves only some; ``make_backend`` in
``controller`` builds one by name):

- ``DenseActiveSetBackend`` ("dense", the default): a Goldfarb-Idnani dual
  active-set method in range-space form on the condensed problem, exact (it
  stops at a KKT point to 1e-9, with iterative refinement), warm-started from
  the previous tick's active set shifted by one step. ``H^-1 C'`` and
  ``S = C H^-1 C'`` are precomputed, so an iteration is a handful of
  length-4N vector operations; one product gives every joint's unconstrained
  optimum and its feasibility check, and only joints with a violated
  constraint enter the active-set loop. The loop runs in C
  (``rtvla.models.mpc.c_kernel``, compiled on first use) or, without a C
  compiler, in numpy (``kernel="numpy"``): the same algorithm.
- ``OsqpBackend`` ("osqp"): OSQP, one problem per joint, built once,
  updated (``q``, ``l``, ``u``) and warm-started every tick, with polishing.
- ``AcadosBackend`` ("acados", optional, ``rtvla.models.mpc.acados_backend``): the
  paper's acados/HPIPM OCP formulation, all joints in one OCP.
"""
