"""Wiring a throttle into the closed loop (``throttle`` in the scenario).

``add_throttle`` puts a ``SpeedThrottle`` between the speed adapter and the
retimer and feeds it from the scenario's throttle source: the simulated
operator (``ThrottleOperator``, watching the true arm and the plan's
progress) or the keyboard (``KeyboardThrottle``).
"""

from __future__ import annotations

from rtvla.diagrams.scenario import ScenarioError
from rtvla.models.operator import OperatorMemory
from rtvla.systems.server.speed_throttle import SpeedThrottle
from rtvla.systems.world.keyboard_throttle import KeyboardThrottle
from rtvla.systems.world.throttle_operator import ThrottleOperator


def add_throttle(b, s, task, objects: dict, q_port, progress_port, speed_factors_port, kinematics=None,
                 keys=None):
    """Add the scenario's throttle to builder ``b``.

    Args:
        b: the ``DiagramBuilder``.
        s: the scenario (``s.throttle.kind`` not empty).
        task, objects: the task and its true object positions (the operator sees them).
        q_port: the true arm joints; progress_port: the plan's demonstration time.
        speed_factors_port: the speed adapter's output.
        kinematics: a ``ToolKinematics`` to share.
        keys: the keyboard's key source (default: this terminal).

    Returns:
        ``(speed_factors, throttle)``: the throttled factors' port (for the
        retimer) and the throttle's port (for the log).
    """
    cfg = s.throttle
    if cfg.kind == "operator":
        memory = OperatorMemory(lever=tuple(cfg.lever) or (0.0,) * len(task.phases), lead=cfg.lead)
        source = b.AddNamedSystem("throttle_operator", ThrottleOperator(
            task, objects, memory, cfg.bound, cfg.reaction_mean, cfg.reaction_spread, seed=s.seed,
            period=cfg.period, kinematics=kinematics))
        b.Connect(q_port, source.GetInputPort("q"))
        b.Connect(progress_port, source.GetInputPort("progress"))
    elif cfg.kind == "keyboard":
        try:
            keyboard = KeyboardThrottle(cfg.bound, keys=keys, period=cfg.period)
        except ValueError as e:  # no terminal to read keys from: the scenario cannot run here
            raise ScenarioError(f"scenario.throttle.kind is 'keyboard', but {e}") from None
        source = b.AddNamedSystem("keyboard_throttle", keyboard)
    else:
        raise ValueError(f"add_throttle: scenario.throttle.kind is {cfg.kind!r}, not 'operator' or 'keyboard'")
    stage = b.AddNamedSystem("speed_throttle", SpeedThrottle(cfg.bound, s.speed.cap))
    b.Connect(speed_factors_port, stage.GetInputPort("speed_factors"))
    b.Connect(source.GetOutputPort("throttle"), stage.GetInputPort("throttle"))
    return stage.GetOutputPort("speed_factors"), source.GetOutputPort("throttle")
