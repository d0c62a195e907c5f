"""Where simulation and measurement disagree, and which missing effect explains it.

Pipeline (``run_gap``): read a measured multi-joint log (``data.read_arm_log``,
built on ``calibration.readers.read_joint_log``) -> replay its commands through
the scenario's LagPlant-equivalent servo model (``model.ServoModel``) ->
characterise the residual (``fit.characterise``) -> search over sets of the
candidate effects (``model.EFFECTS``), each set's parameters fitted together
on a training split and scored on the held-out part (``fit.analyse_gap``: a
beam, bounds widened where they are only search conveniences, look-alikes)
-> the scenario with the effects in its Drake plant path
(``resimulate.scenario_with_effects``, ``rtvla.systems.plant.servo_effects``),
re-simulated in Drake on the held-out data -> report (``report.write_report``).

Modules: ``model`` (replay model, effects), ``data`` (log format and reader),
``fit`` (fitting, ranking, stopping), ``synthetic`` (truth logs with hidden
effects), ``resimulate`` (Drake re-simulation, the new scenario), ``report``
(markdown, PNG, YAML), ``words`` (the verdict's words from the fitted numbers,
bound flags, known equivalences), ``excitation`` (a trajectory that separates
look-alikes), ``bench_gap`` and ``bench_gap_time`` (benchmarks).
"""

from __future__ import annotations

from pathlib import Path

from rtvla.analysis.gap.data import check_joint_range, read_arm_log
from rtvla.analysis.gap.fit import analyse_gap, arm_gravity, check_options, prepare
from rtvla.analysis.gap.resimulate import model_from_scenario
from rtvla.models import arm as arm_model


def run_gap(path, scenario, columns=None, units=None, header="auto", candidates=None,
            min_improvement: float = 0.10, max_effects: int = 3, train_fraction: float = 0.6):
    """Read the log at ``path`` and analyse its gap against ``scenario`` (a ``Scenario``).

    Returns a ``fit.GapResult`` whose ``warnings`` are the log's positions
    outside the arm's limits (``data.check_joint_range``; a position that is
    not a joint angle is a ``ValueError``). ``min_improvement`` (a fraction in [0, 1))
    and ``max_effects`` (an integer >= 1): ``fit.check_options``.
    """

    check_options(min_improvement, max_effects)  # before the log is read
    log = read_arm_log(path, columns, units, header=header, num_joints=arm_model.NUM_JOINTS)
    limits = arm_model.joint_limits()
    warnings = check_joint_range(log, limits.lower, limits.upper, f"gap log {Path(path).name!r}")
    # The scenario's plant path, with the effects a previous run added: a
    # further run looks for what those do not explain.
    nominal = model_from_scenario(scenario)
    data = prepare(log, scenario.servo_period, scenario.delays.t_proprio, train_fraction=train_fraction,
                   gravity_fn=arm_gravity, tau=scenario.plant.tau, t_camera=scenario.delays.t_camera)
    result = analyse_gap(data, nominal, candidates=candidates, min_improvement=min_improvement,
                         max_effects=max_effects)
    result.warnings = warnings
    return result
