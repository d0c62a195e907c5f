"""Benchmark: where a servo tick of the closed loop goes (against the closed loop's speed goal).

``bench_sim`` gives the whole loop's real-time factor; this one splits a
tick into parts, to tell which of them a speed-up can still reach. Each
figure is the best of ``--repeat`` runs of ``--duration`` simulated seconds
(wall microseconds per 4 ms servo tick, one core):

- ``floor_us``: a C++ ``LinearSystem`` lag and a ``VectorLogSink``, no Python:
  what Drake itself costs per tick for the smallest loop;
- ``python_event_us``: what one Python periodic discrete update with an
  empty body adds to that floor (pybind dispatch, the state copies);
- ``pybind_call_us``: per call, inside a Python event: ``get_mutable_value``
  on a discrete group, an abstract state's ``get_value``, an input ``Eval``;
- ``executor_tick_us`` / ``policy_poll_us``: ``ChunkExecutor._tick`` and
  ``AsyncPolicy._poll`` called from Python on the context of a finished 2 s
  LagPlant episode, into a scratch ``DiscreteValues`` (the bodies, without
  Drake's dispatch). The executor's plan index runs on, so its first calls
  follow the plan, one sends a request (into the scratch values), and the
  rest hold with that request outstanding, reading the chunk notification
  every call; the policy, whose input never sees that request, polls idle;
- ``lag_loop_us``: the default scenario with LagPlant, as ``bench_sim``;
  ``lag_loop_idle_us``: the same with the executor's tick and the policy's
  poll replaced by empty bodies (so no chunk is asked for either): the rest
  of the loop, Drake's dispatch of the two events included;
  ``lag_loop_calls_us``: the same with each body reduced to the pybind calls
  it makes on every tick and nothing else (the executor reads its plan and
  writes its reference and status groups; the policy writes its status and
  reads the request): a lower bound for any executor and policy that are
  Python leaves reacting to each other every tick, before any logic and
  before any chunk (no chunk is asked for). Against ``bench_sim``'s goal of
  100x (40 us per tick) it leaves what remains for the logic and the
  per-chunk work (``chunk_us`` times ``chunks_per_s``);
- ``arm_plant_us``: ``ArmPlant`` alone (its own leaves, a constant command):
  the MultibodyPlant's four 1 ms steps per tick and its servo;
  ``arm_leaf_us``: what one more leaf adds to that per tick (a C++ ``Gain``
  on q, no events, the mean of 8): the simulator visits every leaf on every
  plant step, so with ArmPlant each stage of the loop costs this four times
  over before its own work; ``arm_loop_us``: the default scenario with ArmPlant;
  ``arm_loop_idle_us`` / ``arm_loop_calls_us``: as the LagPlant ones, with
  ArmPlant (the goal of 20x is 200 us per tick);
- ``chunk_us``: wall microseconds per chunk, in the default LagPlant loop,
  of the per-chunk work: the policy's inference start (observation, chunk
  model, latency draw) and the executor's receipt (the chunk pulled through
  the speed adapter and the retimer, validated and spliced); ``chunks_per_s``:
  chunks per simulated second there (it grows with the speed-up).

Prints a table, then one line of JSON with the keys above.

Usage: ``python -m rtvla.analysis.bench_sim_parts [--duration 20] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import json
import time
import timeit

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, VectorLogSink

from rtvla.diagrams.closed_loop import build, simulate
from rtvla.diagrams.plant_path import build_arm_alone
from rtvla.diagrams.scenario import load_scenario
from rtvla.models import arm
from rtvla.models.servo.lag import DEFAULT_SERVO_PERIOD, DEFAULT_TAU, pole
from rtvla.systems.client.chunk_executor import ChunkExecutor
from rtvla.systems.server.async_policy import AsyncPolicy

H = DEFAULT_SERVO_PERIOD  # the servo period of the default scenario (s)


class _Probe(LeafSystem):
    """A Python leaf with a periodic discrete update whose body is ``body``."""

    def __init__(self, body):
        super().__init__()
        self.body = body
        self.group = self.DeclareDiscreteState(np.zeros(112))  # the size of the executor's reference
        self.plan = self.DeclareAbstractState(AbstractValue.Make(np.zeros(5000)))
        self.u = self.DeclareVectorInputPort("u", 7)
        self.DeclareStateOutputPort("y", self.group)
        self.DeclarePeriodicDiscreteUpdateEvent(H, 0.0, self._update)

    def _update(self, context, discrete_state):
        self.body(self, context, discrete_state)


def _per_tick(diagram, duration, repeat) -> float:
    best = np.inf
    for _ in range(repeat):
        sim = Simulator(diagram)
        sim.Initialize()
        t = time.perf_counter()
        sim.AdvanceTo(duration)
        best = min(best, time.perf_counter() - t)
    return best / (duration / H) * 1e6


def _floor_loop(body=None):
    # Built here, not in diagrams/: it holds none of the project's stages,
    # only Drake primitives and this benchmark's own probe, to time Drake.
    b = DiagramBuilder()
    n = 7
    a = pole(H, DEFAULT_TAU)
    lag = b.AddSystem(LinearSystem(a * np.eye(n), (1 - a) * np.eye(n), np.eye(n), np.zeros((n, n)), H))
    src = b.AddSystem(ConstantVectorSource(np.ones(n)))
    b.Connect(src.get_output_port(), lag.get_input_port())
    log = b.AddSystem(VectorLogSink(n, H))
    b.Connect(lag.get_output_port(), log.get_input_port())
    if body is not None:
        p = b.AddSystem(_Probe(body))
        b.Connect(lag.get_output_port(), p.get_input_port(0))
    return b.Build()


def _loop_us(plant: str, duration: float, repeat: int) -> float:
    scenario = load_scenario("default", f"{{plant: {{kind: {plant}}}, duration: {duration}}}")
    best = min(simulate(build(scenario), progress_step=duration)[1] for _ in range(repeat))
    return best / (duration / H) * 1e6


def _empty_body(system, context, discrete_state) -> None:
    pass


def _executor_calls(executor, context, discrete_state) -> None:
    # The pybind calls ChunkExecutor._tick makes on every tick (it also reads
    # the chunk notification while a request is outstanding: not counted).
    context.get_abstract_state(executor._plan).get_value()
    discrete_state.get_mutable_value(executor._ref)
    discrete_state.get_mutable_value(executor._status)


def _policy_calls(policy, context, discrete_state) -> None:
    # The pybind calls AsyncPolicy._poll makes on every idle tick.
    discrete_state.get_mutable_value(policy._status)
    policy._request.Eval(context)


def _loop_with_bodies_us(plant: str, tick, poll, duration: float, repeat: int) -> float:
    """The default loop with ``ChunkExecutor._tick`` and ``AsyncPolicy._poll``
    replaced by ``tick`` and ``poll`` (so no chunk is asked for)."""

    saved = ChunkExecutor._tick, AsyncPolicy._poll
    ChunkExecutor._tick, AsyncPolicy._poll = tick, poll
    try:
        return _loop_us(plant, duration, repeat)
    finally:
        ChunkExecutor._tick, AsyncPolicy._poll = saved


def _bodies_us(number: int = 20000) -> tuple[float, float]:
    loop = build(load_scenario("default", "{plant: {kind: lag}, duration: 2}"))
    sim, _ = simulate(loop, progress_step=2.0)
    root = sim.get_mutable_context()
    out = []
    for system, body in ((loop.executor, loop.executor._tick), (loop.policy, loop.policy._poll)):
        context = system.GetMyMutableContextFromRoot(root)
        values = system.AllocateDiscreteVariables()
        out.append(timeit.timeit(lambda: body(context, values), number=number) / number * 1e6)
    return out[0], out[1]


def _arm_diagram(leaves: int = 0):
    """ArmPlant alone on a constant command, plus ``leaves`` C++ Gains on q."""
    return build_arm_alone(H, arm.HOME_Q + 0.1, leaves)


def _arm_leaf_us(duration: float, repeat: int, arm_plant_us: float, leaves: int = 8) -> float:
    """Per leaf, over ``arm_plant_us`` (ArmPlant alone, measured by the caller)."""
    return (_per_tick(_arm_diagram(leaves), duration, repeat) - arm_plant_us) / leaves


def _chunk_us(duration: float) -> tuple[float, float]:
    """(us per chunk, chunks per simulated second) in the default LagPlant loop."""

    spent = [0.0]
    saved = {}

    def timed(cls, name):
        f = saved[(cls, name)] = getattr(cls, name)

        def wrapper(*args, **kwargs):
            t = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t
        setattr(cls, name, wrapper)

    timed(AsyncPolicy, "_start_inference")
    timed(ChunkExecutor, "_receive")
    try:
        loop = build(load_scenario("default", f"{{plant: {{kind: lag}}, duration: {duration}}}"))
        sim, _ = simulate(loop, progress_step=duration)
        chunks = len(loop.executor.splice_log(loop.executor.GetMyContextFromRoot(sim.get_context())))
    finally:
        for (cls, name), f in saved.items():
            setattr(cls, name, f)
    return spent[0] / max(chunks, 1) * 1e6, chunks / duration


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run (default 20)")
    p.add_argument("--repeat", type=int, default=3, help="runs per figure, the best is kept (default 3)")
    a = p.parse_args(argv)
    d, r = a.duration, a.repeat

    floor = _per_tick(_floor_loop(), d, r)
    empty = _per_tick(_floor_loop(lambda s, c, x: None), d, r) - floor
    calls = {
        "get_mutable_value": lambda s, c, x: x.get_mutable_value(s.group),
        "abstract get_value": lambda s, c, x: c.get_abstract_state(s.plan).get_value(),
        "input Eval": lambda s, c, x: s.u.Eval(c),
    }
    call_us = {k: _per_tick(_floor_loop(f), d, r) - floor - empty for k, f in calls.items()}
    executor_us, policy_us = _bodies_us()
    arm_us = _per_tick(_arm_diagram(), d, r)
    result = {
        "floor_us": round(floor, 1), "python_event_us": round(empty, 1),
        "pybind_call_us": {k: round(v, 1) for k, v in call_us.items()},
        "executor_tick_us": round(executor_us, 1), "policy_poll_us": round(policy_us, 1),
        "arm_plant_us": round(arm_us, 1), "arm_leaf_us": round(_arm_leaf_us(d, r, arm_us), 1),
    }
    for plant in ("lag", "arm"):
        result[f"{plant}_loop_us"] = round(_loop_us(plant, d, r), 1)
        result[f"{plant}_loop_idle_us"] = round(_loop_with_bodies_us(plant, _empty_body, _empty_body, d, r), 1)
        result[f"{plant}_loop_calls_us"] = round(
            _loop_with_bodies_us(plant, _executor_calls, _policy_calls, d, r), 1)
    chunk_us, chunk_rate = _chunk_us(d)
    result.update(chunk_us=round(chunk_us, 1), chunks_per_s=round(chunk_rate, 2))
    print(f"{'part':<68} {'us/tick':>8}")
    rows = [("C++ lag + logger (floor)", result["floor_us"]),
            ("+ one Python periodic update, empty body", result["python_event_us"])]
    rows += [(f"+ one pybind call in it: {k}", v) for k, v in result["pybind_call_us"].items()]
    rows += [("ChunkExecutor._tick body, called from Python", result["executor_tick_us"]),
             ("AsyncPolicy._poll body, called from Python", result["policy_poll_us"]),
             ("ArmPlant alone (constant command)", result["arm_plant_us"]),
             ("+ one leaf more (4 plant steps per tick)", result["arm_leaf_us"])]
    for plant, name in (("lag", "LagPlant"), ("arm", "ArmPlant")):
        rows += [(f"closed loop, {name}", result[f"{plant}_loop_us"]),
                 (f"closed loop, {name}, executor tick and policy poll empty", result[f"{plant}_loop_idle_us"]),
                 (f"closed loop, {name}, the two bodies' per-tick pybind calls only", result[f"{plant}_loop_calls_us"])]
    for name, v in rows:
        print(f"{name:<68} {v:>8.1f}")
    print(f"per chunk (policy start + executor receipt, LagPlant loop): {result['chunk_us']:.0f} us, "
          f"{result['chunks_per_s']:.2f} chunks/s = {result['chunk_us'] * result['chunks_per_s'] * H:.1f} us/tick")
    print(f"goals (bench_sim): 100x with LagPlant = {0.01 * H * 1e6:.0f} us/tick, "
          f"20x with ArmPlant = {0.05 * H * 1e6:.0f} us/tick")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
