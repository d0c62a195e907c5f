"""The chunk model a scenario's ``AsyncPolicy`` asks, and its latency.

One place for the choice, used by the closed loop (``build``) and by
``rtvla serve`` (``rtvla.diagrams.policy_server``), so that a served model is
exactly the one an in-process episode would ask:

- ``policy.kind: scripted`` (no task): ``ScriptedPathPolicy`` on the demonstration
  path generated from the scenario's seed;
- ``surrogate`` (a task): ``SurrogateVla`` on the task, seeded by the scenario;
- ``remote``: ``RemotePolicy``, a client of a server at ``policy.url``.
"""

from __future__ import annotations

import numpy as np

from rtvla.diagrams.scenario import Scenario, ScenarioError
from rtvla.models import arm
from rtvla.models.demo_path import generate_demo_path
from rtvla.models.faults import fault_windows
from rtvla.models.inference_latency import InferenceLatency
from rtvla.models.remote_policy import MeasuredLatency, RemotePolicy, RemotePolicyError
from rtvla.models.scripted_policy import ScriptedPathPolicy
from rtvla.models.server_faults import ServerFaults
from rtvla.models.surrogate_vla import SurrogateVla, SurrogateVlaParams
from rtvla.models.tasks import get_task


def initial_q(s: Scenario) -> np.ndarray:
    """The arm's rest pose at t = 0: ``initial_q`` or the arm's home pose."""
    return np.asarray(s.initial_q, dtype=float) if s.initial_q else arm.HOME_Q.copy()


def prompt(s: Scenario) -> str:
    """The instruction a remote policy is sent: the task's name, or the scripted follower's."""
    return s.task.name or "follow the demonstration"


def local_chunk_model(s: Scenario, q0=None, kinematics=None):
    """The surrogate VLA on ``s``'s task, or the scripted follower without one."""
    q0 = initial_q(s) if q0 is None else np.asarray(q0, float)
    if s.task.name:
        return SurrogateVla(get_task(s.task.name), q0, s.policy.horizon, s.policy.dt_demo,
                            SurrogateVlaParams(s.policy.perception_noise, s.policy.memory, s.policy.tail_drift),
                            seed=s.seed, kinematics=kinematics)
    limits = arm.joint_limits()
    path = generate_demo_path(s.seed, q0, duration=s.duration * s.speed.factor + s.policy.horizon * s.policy.dt_demo,
                              amplitude=s.demo.amplitude, move_time=s.demo.move_time,
                              dwell_time=s.demo.dwell_time, kind=s.demo.kind,
                              lower=limits.lower, upper=limits.upper)
    return ScriptedPathPolicy(path, s.policy.horizon, s.policy.dt_demo)


def chunk_model(s: Scenario, q0=None, kinematics=None):
    """The model ``s``'s policy asks (module docstring); a remote one is connected here,
    so an unreachable server is a ``ScenarioError`` before the run."""
    if s.policy.kind != "remote":
        return local_chunk_model(s, q0, kinematics)
    try:
        return RemotePolicy(s.policy.url, s.policy.horizon, arm.NUM_JOINTS, s.policy.dt_demo, prompt=prompt(s),
                            timeout=s.policy.timeout)
    except RemotePolicyError as e:
        raise ScenarioError(f"scenario.policy.url: {e}") from None


def latency(s: Scenario, model):
    """``AsyncPolicy``'s latency: the scenario's model, or the measured round trip."""
    lat = s.policy.latency
    if lat.kind == "measured":
        return MeasuredLatency(model)
    return InferenceLatency(lat.kind, lat.mean, lat.spread, lat.minimum)


def server_faults(s: Scenario) -> ServerFaults:
    """The policy server's faults of ``s`` (``faults.inference_stall``,
    ``server_silence``, ``malformed_chunk``), with the silence windows drawn
    over the episode."""
    f = s.faults
    silence = fault_windows(s.seed, "server_silence", f.server_silence.rate, tuple(f.server_silence.duration),
                            s.duration)
    return ServerFaults(f.inference_stall.rate, tuple(f.inference_stall.duration), tuple(silence),
                        f.malformed_chunk.rate, tuple(f.malformed_chunk.kinds), tuple(arm.joint_limits().upper))
