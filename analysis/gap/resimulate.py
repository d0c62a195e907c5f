"""Re-simulate a measured log's commands in Drake, through a scenario's plant path.

The gap workflow fits effects in its numpy replay (``model``); item 5 of issue
7 puts them into the Drake plant path (``rtvla.systems.plant.servo_effects``,
scenario ``plant.effects``). This module closes the loop: it builds a small
Drake diagram from the *same systems* the closed loop uses for a scenario's
plant (``rtvla.diagrams.plant_path.build_command_replay``) -- the
first-order lag ``LagPlant`` (the model the gap is measured against), with
``ServoEffects`` around it when the scenario has effects --
drives it with the log's commands (held on the servo grid, as the servo
samples them), records what the encoder reads and the link position every
servo period, and evaluates them at the log's stamps: a reading stamped ``t``
holds the encoder's value at ``t - t_proprio`` (``ProprioSensor``'s rule), a
frame stamped ``s`` shows the link at ``s - t_camera`` (``DelayedCamera``'s,
linear between servo periods, as the replay: a real exposure falls anywhere).

``scenario_with_effects`` turns a gap result into the scenario that includes
the effects (``plant.effects``; a camera offset corrects ``delays.t_camera``).
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.analysis import Simulator

from rtvla.analysis.gap.fit import max_per_joint, pooled_rms, rms_per_joint
from rtvla.analysis.gap.model import EFFECTS, ServoModel, read_grid
from rtvla.diagrams.plant_path import build_command_replay
from rtvla.diagrams.scenario import EffectConfig, validate
from rtvla.models.servo.effects import PARAMS


def model_from_scenario(scenario) -> ServoModel:
    """The replay model of ``scenario``'s plant path: its lag and delays plus
    the effects it already has (``plant.effects``)."""
    m = ServoModel(scenario.plant.tau, scenario.servo_period, scenario.delays.t_proprio)
    for e in scenario.plant.effects:
        m = m.with_effect(e.name, {k: np.asarray(v, dtype=float) for k, v in e.params.items()})
    return m


def scenario_with_effects(scenario, model: ServoModel, num_joints: int, name_suffix: str = "+gap"):
    """A copy of ``scenario`` whose plant path includes ``model``'s effects:
    ``plant.effects`` lists them (per joint, SI units; a quantiser's dither,
    a property of the measurement, is left out), a ``camera_offset`` o
    becomes ``delays.t_camera + o``. Validated."""

    s = copy.deepcopy(scenario)
    s.name = scenario.name + name_suffix
    effects = []
    for name, values in model.effects.items():
        if name == "camera_offset":
            s.delays.t_camera = float(scenario.delays.t_camera + np.ravel(values["o"])[0])
            continue
        effects.append(EffectConfig(name=name, params={k: [float(x) for x in np.broadcast_to(
            np.asarray(values[k], dtype=float), (num_joints,))] for k in PARAMS[name][1]}))
    s.plant.effects = effects
    validate(s, num_joints=num_joints)
    return s


def resimulate(scenario, data) -> list:
    """Drake's predictions for ``data`` (a ``fit.GapData``) through
    ``scenario``'s plant path (module docstring): one array per channel,
    readings then camera frames, as ``fit.residuals`` orders them."""
    n, h = data.num_joints, scenario.servo_period
    K = data.y_grid.shape[0]
    replay = build_command_replay(scenario, data.q0, data.y_grid)
    sim = Simulator(replay.diagram)
    ctx = sim.get_mutable_context()
    replay.plant.set_initial_q(ctx, data.q0)
    sim.AdvanceTo(K * h)
    # A sink at t_k records the value before t_k's updates: the grid value q[k].
    read_grid_, link_grid_ = (s.FindLog(ctx).data().T[:K + 1] for s in (replay.read_log, replay.link_log))
    t_proprio = scenario.delays.t_proprio - replay.plant.reading_shift
    out = [read_grid(read_grid_[:, j], data.t0, h, data.t_reported[j], t_proprio) for j in range(n)]
    if data.has_camera:
        # as the replay (model.predict_camera): the camera's delay blended between grid values
        out += [read_grid(link_grid_[:, j], data.t0, h, data.t_camera[j], 0.0, scenario.delays.t_camera)
                for j in range(n)]
    return out


def drake_table(scenario, data, part: str = "test") -> dict:
    """Per joint held-out residual RMS and max of ``scenario`` re-simulated in
    Drake (readings), the camera's per joint RMS (with frames), and the
    pooled RMS over all channels."""

    pred = resimulate(scenario, data)
    res = [m - p for m, p in zip(data.measured, pred)]
    mask = data.mask(part)
    n = data.num_joints
    out = {"rms": rms_per_joint(res[:n], mask[:n]), "max": max_per_joint(res[:n], mask[:n]),
           "pooled_rms": pooled_rms(res, mask), "residuals": res}
    if data.has_camera:
        out["camera_rms"] = rms_per_joint(res[n:], mask[n:])
    return out


__all__ = ["model_from_scenario", "scenario_with_effects", "resimulate", "drake_table", "EFFECTS"]
