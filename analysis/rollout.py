"""Rollouts: many seeded task episodes, run in worker processes, as one table.

One episode is an ``EpisodeSpec``: the task, the speed factor, the executor
mode, the seed, the plant kind, a delay scale, any other scenario fields set
to grid values, and extra YAML overrides. ``build_scenario(spec)`` turns it
into a validated ``Scenario`` (starting from the task's named scenario,
``rtvla scenarios``), ``run_episode(spec)`` simulates it and returns one row
(a dict of scalars, ``ROW_COLUMNS`` below, then every other scalar of the
episode's summary), and ``rollout(...)`` runs N seeds of one condition in
worker processes and returns a pandas DataFrame, one row per episode.

Why worker processes: Python systems in a built Drake diagram are never
freed (docs/design.md, Drake, used well), so a loop over episodes in one process grows without
bound. Episodes run in a pool of worker processes, each replaced after
``max_tasks_per_child`` episodes, which keeps memory bounded (``run_specs``
says why that pool is a ``multiprocessing.Pool``).

The row (``EpisodeSpec`` fields first, then the outcome):

- ``task`` (the task's name, e.g. ``pick_and_latch``), ``speed``, ``mode``,
  ``plant``, ``delay_scale``, one column per grid field (its dotted path,
  e.g. ``policy.latency.mean``), ``seed``;
- ``success`` (bool), ``outcome`` (``success``, ``failure``, or ``running``
  when ``duration`` ran out before the monitor judged the task);
- ``failure_time`` (s, nan without a failure), ``failure_phase`` (name, ``""``
  without), ``failure_phase_index`` (-1 without), ``failure_kind`` (the
  phase's kind: transit, precise, contact, grasp, ...; ``""`` without),
  ``failure_precise`` (the phase is a bottleneck kind,
  ``PhaseSpec.precise``; False without a failure), ``failure_cause``;
  ``failure_progress`` (the plan's demonstration time when the task failed
  over the task's demonstration time, in [0, 1]: where in the task it
  failed, comparable across speeds; nan without a failure);
- ``cycle_time`` (s, when it succeeded), ``progress`` (fraction of phases
  passed), ``n_chunks``, ``n_inferences``, ``wall_time`` (s of computer
  time), and every other scalar of the summary (``rtvla.diagrams.summary``):
  tracking error, peaks, latencies, ``splice_step_max`` and
  ``chunk_step_max`` when the executor reports them, ...
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import json
import math
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
import typing
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np
import pandas as pd
from tqdm import tqdm

from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.logs import json_safe
from rtvla.diagrams.scenario import Scenario, ScenarioError, apply_overrides, load_scenario, scenario_names, validate
from rtvla.models.chunk_plan import MODES  # the executor's own list: rtc, naive, sync
from rtvla.models.tasks import get_task

PLANTS = ("arm", "lag")
# What "delay" means on the sweep's delay axis: every latency the real stack
# suffers, scaled together -- the three sensing delays and the whole inference
# latency distribution (mean, spread and floor, so its shape is kept and a
# uniform latency stays valid). Not the client's *estimate* of its latency
# (``executor.predicted_latency``): that is a setting, grid it separately.
DELAY_FIELDS = ("delays.t_camera", "delays.t_readout", "delays.t_proprio",
                "policy.latency.mean", "policy.latency.spread", "policy.latency.minimum")
# Fields that have their own axis (an ``EpisodeSpec`` field), so a grid over
# them would say the same thing twice.
RESERVED_FIELDS = {"speed.factor": "speed", "seed": "seed", "plant.kind": "plant", "task.name": "task",
                   "executor.mode": "mode"}
ROW_COLUMNS = ("task", "speed", "mode", "plant", "delay_scale", "seed", "success", "outcome", "failure_time",
               "failure_phase", "failure_phase_index", "failure_kind", "failure_precise", "failure_cause",
               "failure_progress", "cycle_time", "progress", "n_chunks", "n_inferences", "wall_time")


class RolloutError(ScenarioError):
    """A rollout or sweep argument that cannot be used (names the argument and value)."""


# ------------------------------------------------------------ the arguments

@functools.cache
def task_scenarios() -> dict:
    """``{task name: named scenario}`` for every named scenario that has a task
    (``pick_and_latch: latch``, ...)."""
    out = {}
    for name in scenario_names():
        s = load_scenario(name)
        if s.task.name:
            out.setdefault(s.task.name, name)
    return out


def resolve_task(name: str) -> tuple[str, str]:
    """``(task name, scenario name)`` for a task given by its name
    (``pick_and_latch``) or by its named scenario (``latch``); a
    ``RolloutError`` listing both otherwise."""
    by_task = task_scenarios()
    if name in by_task:
        return name, by_task[name]
    for task, scenario in by_task.items():
        if scenario == name:
            return task, scenario
    known = ", ".join(f"{t} ({s})" for t, s in sorted(by_task.items()))
    raise RolloutError(f"unknown task {name!r}; the tasks (and their scenarios) are: {known}")


def check_mode(mode: str) -> str:
    if mode not in MODES:
        raise RolloutError(f"unknown mode {mode!r}; the modes are: {', '.join(MODES)}")
    return mode


def _finite_number(value, what: str, allow_zero: bool) -> float:
    bound = ">= 0" if allow_zero else "> 0"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise RolloutError(f"{what} must be a number {bound}, got {value!r}") from None
    if not (math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise RolloutError(f"{what} must be a finite number {bound}, got {value!r}")
    return v


def check_speed(speed) -> float:
    return _finite_number(speed, "speed", allow_zero=False)


def check_plant(plant: str) -> str:
    if plant not in PLANTS:
        raise RolloutError(f"unknown plant {plant!r}; the plants are: {', '.join(PLANTS)}")
    return plant


def check_delay_scale(scale) -> float:
    return _finite_number(scale, "delay scale", allow_zero=True)


def check_workers(jobs, max_tasks_per_child) -> None:
    for name, v in (("jobs", jobs), ("max_tasks_per_child", max_tasks_per_child)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise RolloutError(f"{name} must be an integer >= 1, got {v!r}")


def field_type(path: str):
    """The Python type (float, int, bool, str) of the scalar scenario field at
    dotted ``path``; a ``RolloutError`` naming it if there is no such scalar
    field or it has its own axis."""
    if path in RESERVED_FIELDS:
        raise RolloutError(f"grid field {path!r} has its own axis: use the {RESERVED_FIELDS[path]} argument")
    schema = Scenario
    parts = path.split(".")
    for i, part in enumerate(parts):
        names = [f.name for f in dataclasses.fields(schema)]
        if part not in names:
            where = ".".join(parts[:i]) or "the scenario"
            raise RolloutError(f"unknown grid field {path!r}: {where} has no field {part!r} "
                               f"(its fields: {', '.join(names)})")
        t = typing.get_type_hints(schema)[part]
        if i < len(parts) - 1:
            if not dataclasses.is_dataclass(t):
                raise RolloutError(f"unknown grid field {path!r}: {'.'.join(parts[:i + 1])} is not a group")
            schema = t
    if dataclasses.is_dataclass(t):
        raise RolloutError(f"grid field {path!r} is a group: name one of its fields "
                           f"({', '.join(path + '.' + f.name for f in dataclasses.fields(t))})")
    if t not in (float, int, bool, str):
        raise RolloutError(f"grid field {path!r} is not a single number, flag or name, so it cannot be a grid axis")
    return t


def parse_value(path: str, text):
    """``text`` (a string or a number) as a value of the scenario field at ``path``."""
    t = field_type(path)
    if not isinstance(text, str):
        if t is float and isinstance(text, (int, float)) and not isinstance(text, bool):
            return float(text)
        if isinstance(text, t) and not (t is int and isinstance(text, bool)):
            return text
        text = str(text)
    text = text.strip()
    try:
        if t is float:
            return float(text)
        if t is int:
            return int(text)
        if t is bool:
            return {"true": True, "false": False}[text.lower()]
    except (ValueError, KeyError):
        kind = {float: "a number", int: "an integer", bool: "true or false"}[t]
        raise RolloutError(f"grid field {path!r}: value {text!r} is not {kind}") from None
    return text


def parse_grid(text: str) -> tuple[str, tuple]:
    """``"FIELD=v1,v2"`` -> ``(FIELD, (v1, v2))``, values typed by the field."""
    if "=" not in text:
        raise RolloutError(f"grid {text!r} must be FIELD=v1,v2,... (a dotted scenario field, e.g. "
                           f"executor.horizon=10,15)")
    path, _, values = text.partition("=")
    path = path.strip()
    items = [v for v in values.split(",") if v.strip()]
    if not items:
        raise RolloutError(f"grid field {path!r} has no values")
    return path, tuple(parse_value(path, v) for v in items)


# ------------------------------------------------------------ one episode

def _canonical(v):
    """A JSON-stable form of a key value (floats as floats, so 2 and 2.0 agree)."""
    if isinstance(v, bool) or isinstance(v, str):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    return float(v)


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that defines one episode.

    Args:
        task: a task name or its named scenario (``latch`` or ``pick_and_latch``).
        speed: the speed factor (> 0), ``speed.factor``.
        mode: the executor mode, one of ``MODES``, ``executor.mode``.
        seed: the episode's seed (objects, perception, latencies).
        plant: ``arm`` (ArmPlant) or ``lag`` (LagPlant), ``plant.kind``.
        delay_scale: multiplies every field of ``DELAY_FIELDS`` (>= 0).
        grid: ``((dotted field, value), ...)``: further scenario fields.
        overrides: YAML text applied to the task's scenario first (``--set``);
            the other arguments win over it.
    """

    task: str
    speed: float
    mode: str = "rtc"
    seed: int = 0
    plant: str = "arm"
    delay_scale: float = 1.0
    grid: tuple = ()
    overrides: str = ""

    def __post_init__(self):
        # Normalise so that equal episodes compare (and hash, and key) equal.
        object.__setattr__(self, "task", resolve_task(self.task)[0])
        object.__setattr__(self, "speed", check_speed(self.speed))
        object.__setattr__(self, "mode", check_mode(self.mode))
        object.__setattr__(self, "plant", check_plant(self.plant))
        object.__setattr__(self, "delay_scale", check_delay_scale(self.delay_scale))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise RolloutError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        grid = tuple((str(p), parse_value(str(p), v)) for p, v in dict(self.grid).items())
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "overrides", self.overrides or "")

    def key(self) -> dict:
        """The episode's identity within a sweep: every axis value and the seed
        (not ``overrides``, which a sweep holds fixed). Plain JSON values."""
        out = {"task": self.task, "speed": self.speed, "mode": self.mode, "plant": self.plant,
               "delay_scale": self.delay_scale, "seed": self.seed}
        out.update({p: _canonical(v) for p, v in self.grid})
        return {k: _canonical(v) for k, v in out.items()}

    def key_id(self) -> str:
        """A short stable hash of ``key()``: the same on every machine and run."""
        text = json.dumps(self.key(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(text.encode()).hexdigest()[:20]


def _nested(path: str, value) -> dict:
    out = value
    for part in reversed(path.split(".")):
        out = {part: out}
    return out


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _get(obj, path: str):
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _override_paths(text: str) -> list:
    """The dotted paths of the fields the YAML overrides ``text`` sets (into
    mappings, not into lists); a ``ScenarioError`` if it is not a valid
    override (``apply_overrides``'s own check)."""
    from pydrake.common.yaml import yaml_load

    if not (text or "").strip():
        return []
    apply_overrides(Scenario(), text, source="--set")  # unknown keys, bad values, bad YAML: its errors
    paths = []

    def walk(data, prefix):
        for k, v in data.items():
            if isinstance(v, dict) and v:
                walk(v, f"{prefix}{k}.")
            else:
                paths.append(f"{prefix}{k}")
    walk(yaml_load(data=text) or {}, "")
    return paths


def check_overrides(text: str) -> str:
    """``text`` (the ``--set`` YAML of a rollout or sweep), or a
    ``RolloutError`` if it sets a field that has its own axis: the axis
    would silently win (speed, seed, plant, mode), or the rows would name
    another task than the one that ran (task.name)."""
    for path in _override_paths(text):
        if path in RESERVED_FIELDS:
            raise RolloutError(f"--set sets {path!r}, which has its own axis: use the {RESERVED_FIELDS[path]} "
                               f"argument")
    return text or ""


def canonical_overrides(text: str) -> str:
    """The overrides ``text`` as the typed values of the fields it sets
    (sorted JSON): equal for texts that set the same values however they are
    written ("{duration: 3}" and "{duration:  3.0}")."""
    paths = _override_paths(text)
    if not paths:
        return ""
    s = apply_overrides(Scenario(), text, source="--set")

    def plain(v):  # a dataclass (an effect) or a list of them as plain data
        if dataclasses.is_dataclass(v):
            return dataclasses.asdict(v)
        return [plain(x) for x in v] if isinstance(v, list) else v
    return json.dumps(json_safe({p: plain(_get(s, p)) for p in paths}), sort_keys=True)


def build_scenario(spec: EpisodeSpec) -> Scenario:
    """The validated ``Scenario`` of ``spec``: the task's named scenario, then
    ``spec.overrides``, then the grid fields, plant, speed, seed and mode, then
    ``DELAY_FIELDS`` multiplied by ``spec.delay_scale``. A ``ScenarioError``
    names any field that cannot be used."""
    _, scenario_name = resolve_task(spec.task)
    s = load_scenario(scenario_name, spec.overrides or None)
    axes = {"plant": {"kind": spec.plant}, "speed": {"factor": spec.speed}, "seed": spec.seed,
            "executor": {"mode": spec.mode}}
    for path, value in spec.grid:
        axes = _merge(axes, _nested(path, value))
    # JSON is YAML: the override is exactly these values, quoted as needed.
    s = apply_overrides(s, json.dumps(axes), source="rollout")
    if spec.delay_scale != 1.0:
        scaled = {}
        for path in DELAY_FIELDS:
            scaled = _merge(scaled, _nested(path, float(_get(s, path)) * spec.delay_scale))
        s = apply_overrides(s, json.dumps(scaled), source="rollout delay scale")
    validate(s)
    return s


def _scalar(v):
    """v as a plain scalar (None for a list or mapping, which do not go in a row)."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str):
        return v
    return None


def episode_row(spec: EpisodeSpec, summary: dict, log: pd.DataFrame | None = None) -> dict:
    """The table row of an episode of ``spec`` from its ``summary`` (and its
    ``log``, for ``failure_progress``). Columns: the module docstring."""

    task = get_task(spec.task)
    names = [p.name for p in task.phases]
    failed = summary.get("outcome") == "failure"
    phase = summary.get("failure_phase", "") if failed else ""
    index = names.index(phase) if phase else -1
    progress_at_failure = float("nan")
    if failed and log is not None and "executor.s" in log.columns:
        # The plan's demonstration time at the failure: where in the task it
        # happened, independent of the speed the task ran at.
        at = log[log["time"] <= summary["failure_time"] + 1e-9]
        if len(at):
            progress_at_failure = float(np.clip(at["executor.s"].iloc[-1] / task.demo_time, 0.0, 1.0))
    row = dict(spec.key())
    row.update({
        "success": bool(summary.get("success", False)),
        "outcome": summary.get("outcome", ""),
        "failure_time": float(summary.get("failure_time", float("nan"))),
        "failure_phase": phase,
        "failure_phase_index": index,
        "failure_kind": task.phases[index].kind if index >= 0 else "",
        "failure_precise": bool(task.phases[index].precise) if index >= 0 else False,
        "failure_cause": summary.get("failure_cause", "") if failed else "",
        "failure_progress": progress_at_failure,
        "cycle_time": float(summary.get("cycle_time", float("nan"))),
        "progress": float(summary.get("progress", float("nan"))),
        "n_chunks": int(summary["n_chunks"]),
        "n_inferences": int(summary["n_inferences"]),
        "wall_time": float(summary["wall_time"]),
    })
    for k, v in summary.items():
        if k not in row and k != "seed":
            v = _scalar(v)
            if v is not None:
                row[k] = v
    return row


def run_episode(spec: EpisodeSpec) -> dict:
    """Build and simulate the episode of ``spec``; return its row (``episode_row``)."""

    result = run(build_scenario(spec))
    return episode_row(spec, result.summary, result.log)


# ------------------------------------------------------------ many episodes

def _worker_init(parent_pid: int) -> None:
    # Ctrl-C is the main process's to handle: it lets the running episodes
    # finish (and be stored) instead of losing them mid-episode.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Matplotlib, if anything imports it in a worker, must not look for a display.
    os.environ.setdefault("MPLBACKEND", "Agg")
    # A killed main process cannot stop its workers: they stop themselves.
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True).start()


def _exit_with_parent(parent_pid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_pool(workers: int, max_tasks_per_child: int):
    """The episode workers: a ``multiprocessing.Pool(maxtasksperchild=K)``,
    not a ``ProcessPoolExecutor(max_tasks_per_child=K)``: on Python 3.11-3.13
    the latter deadlocks once a worker retires with episodes still queued
    (CPython gh-115634; seen here: a 150-episode sweep stopped after 8).
    ``run_specs`` hands out at most ``workers`` episodes at a time, so an
    interrupt only waits for the running ones."""
    # ``spawn``: a clean interpreter per worker (no Drake state inherited).
    return multiprocessing.get_context("spawn").Pool(workers, initializer=_worker_init, initargs=(os.getpid(),),
                                                     maxtasksperchild=max_tasks_per_child)


def run_specs(specs: Iterable[EpisodeSpec], jobs: int = 2, max_tasks_per_child: int = 4,
              on_row: Callable[[EpisodeSpec, dict], None] | None = None,
              progress: bool = True, desc: str = "episodes",
              done_before: int = 0, worker: Callable[[EpisodeSpec], dict] | None = None
              ) -> Iterator[tuple[EpisodeSpec, dict]]:
    """Run ``specs`` in ``jobs`` worker processes; yield ``(spec, row)`` as each
    episode finishes (in finishing order), after calling ``on_row(spec, row)``.

    Args:
        specs: the episodes.
        jobs: worker processes (>= 1).
        max_tasks_per_child: a worker is replaced after this many episodes
            (Drake's Python systems are never freed, docs/design.md, Drake, used well).
        on_row: called in this process for each finished episode, before it
            is yielded (e.g. to store it at once).
        progress: a tqdm bar on stderr.
        desc: the bar's label.
        done_before: episodes of the same job finished earlier (a resumed
            sweep): the bar counts them as done.
        worker: runs one episode in a worker and returns its row (default
            ``run_episode``); a picklable module-level callable, e.g. a
            ``functools.partial`` of one.

    An episode that raises stops the run: the episodes still running are
    waited for (and reported through ``on_row``), no new one starts, then the
    exception is raised. A KeyboardInterrupt does the same (a second one
    abandons the running episodes). Workers ignore SIGINT and exit by
    themselves if this process dies.
    """
    todo = collections.deque(specs)
    check_workers(jobs, max_tasks_per_child)
    if not todo:
        return
    workers = min(jobs, len(todo))
    bar = tqdm(total=len(todo) + done_before, initial=done_before, desc=desc, unit="ep", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    pool = _worker_pool(workers, max_tasks_per_child)
    finished: queue.Queue = queue.Queue()
    in_flight = n_ok = n_done = 0
    stop: BaseException | None = None
    try:
        while True:
            try:
                while todo and stop is None and in_flight < workers:
                    spec = todo.popleft()
                    pool.apply_async(worker or run_episode, (spec,),
                                     callback=lambda row, s=spec: finished.put((s, row, None)),
                                     error_callback=lambda e, s=spec: finished.put((s, None, e)))
                    in_flight += 1
                if not in_flight:
                    break
                # A timeout, so that Ctrl-C is seen while waiting.
                spec, row, exc = finished.get(timeout=0.5)
            except queue.Empty:
                continue
            except KeyboardInterrupt as e:
                if isinstance(stop, KeyboardInterrupt):
                    raise  # the second one: abandon the running episodes
                stop = e
                bar.write(f"interrupted: finishing the {in_flight} running episode(s) "
                          "(Ctrl-C again to abandon them)", file=sys.stderr)
                continue
            in_flight -= 1
            if exc is not None:
                stop = stop or exc
                continue
            n_ok += bool(row["success"])
            n_done += 1
            bar.set_postfix_str(f"success {n_ok}/{n_done}", refresh=False)  # before update(), which draws
            bar.update(1)
            if on_row is not None:
                on_row(spec, row)
            yield spec, row
        if stop is not None:
            raise stop
    finally:
        bar.close()
        if in_flight:
            pool.terminate()
        else:
            pool.close()
        pool.join()


def rollout(task: str, speed: float, mode: str = "rtc", episodes: int | None = None,
            seeds: Iterable[int] | None = None, plant: str = "arm", overrides: str = "",
            delay_scale: float = 1.0, grid: dict | None = None, jobs: int = 2,
            max_tasks_per_child: int = 4, progress: bool = True) -> pd.DataFrame:
    """Run seeded episodes of one condition in worker processes.

    Args:
        task: a task name or its named scenario (``latch``).
        speed: the speed factor (> 0).
        mode: the executor mode (``MODES``).
        episodes: run seeds ``0 .. episodes-1`` (>= 1); or give ``seeds``.
        seeds: the seeds to run (instead of ``episodes``).
        plant: ``arm`` or ``lag``.
        overrides: YAML text on top of the task's scenario (``--set``).
        delay_scale: multiplies ``DELAY_FIELDS``.
        grid: ``{dotted field: value}``, further scenario fields.
        jobs: worker processes.
        max_tasks_per_child: episodes per worker before it is replaced.
        progress: a tqdm bar on stderr.

    Returns:
        A DataFrame, one row per episode (columns: the module docstring),
        sorted by seed. Every argument is checked before anything runs: a
        bad one is a ``RolloutError``/``ScenarioError`` naming it.
    """
    if seeds is None:
        if episodes is None:
            raise RolloutError("give episodes (run seeds 0..episodes-1) or seeds")
        if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
            raise RolloutError(f"episodes must be an integer >= 1, got {episodes!r}")
        seeds = range(int(episodes))
    seeds = list(seeds)
    if not seeds:
        raise RolloutError("seeds must not be empty")
    overrides = check_overrides(overrides)
    specs = [EpisodeSpec(task, speed, mode, seed, plant, delay_scale, tuple((grid or {}).items()), overrides)
             for seed in seeds]
    check_workers(jobs, max_tasks_per_child)
    build_scenario(specs[0])  # a bad field fails here, in this process, before any worker starts
    rows = [row for _, row in run_specs(specs, jobs, max_tasks_per_child, progress=progress,
                                        desc=f"{specs[0].task} {specs[0].speed:g}x {mode}")]
    return order_columns(pd.DataFrame(rows)).sort_values("seed", kind="stable").reset_index(drop=True)


def order_columns(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with the key and outcome columns (``ROW_COLUMNS`` and the grid
    fields) first, the rest after, in their order."""
    first = [c for c in ROW_COLUMNS[:5] if c in table.columns]
    grid = [c for c in table.columns if "." in c and c not in first]
    rest = [c for c in ROW_COLUMNS[5:] if c in table.columns]
    others = [c for c in table.columns if c not in first + grid + rest]
    return table[first + grid + rest + others]


def describe(table: pd.DataFrame) -> str:
    """A short text summary of an episode table: success rate, failures by
    phase kind and by cause, median cycle time of the successes."""
    n = len(table)
    ok = int(table["success"].sum())
    lines = [f"success {ok}/{n} ({ok / n:.0%})" if n else "no episodes"]
    failed = table[table["outcome"] == "failure"]
    if len(failed):
        by_kind = failed["failure_kind"].value_counts()
        by_cause = failed["failure_cause"].value_counts()
        lines.append("failures by phase kind: " + ", ".join(f"{k} {v}" for k, v in by_kind.items()))
        lines.append("failures by cause: " + ", ".join(f"{k} {v}" for k, v in by_cause.items()))
        top = failed["failure_phase"].value_counts().head(3)
        lines.append("most failed phases: " + ", ".join(f"{k} {v}" for k, v in top.items()))
    running = int((table["outcome"] == "running").sum())
    if running:
        lines.append(f"not judged before the time limit (outcome running): {running}")
    ct = table.loc[table["success"].astype(bool), "cycle_time"]
    if len(ct):
        lines.append(f"median cycle time {ct.median():.2f} s (min {ct.min():.2f}, max {ct.max():.2f}, "
                     f"{len(ct)} successes)")
    else:
        lines.append("median cycle time: no successful episode")
    return "\n".join(lines)


def write_table(table: pd.DataFrame, out) -> list:
    """Write ``table`` to ``out``: a ``.parquet`` or ``.csv`` file, or a folder
    (created if needed) that gets ``episodes.parquet`` and ``episodes.csv``.
    Returns the paths written."""
    from pathlib import Path

    out = Path(out)
    if out.suffix == ".parquet":
        paths = [out]
    elif out.suffix == ".csv":
        paths = [out]
    elif out.suffix:
        raise RolloutError(f"--out {str(out)!r}: give a .parquet or .csv file, or a folder")
    else:
        paths = [out / "episodes.parquet", out / "episodes.csv"]
    for p in paths:
        p.parent.mkdir(parents=True, exist_ok=True)
        if p.suffix == ".parquet":
            table.to_parquet(p, index=False)
        else:
            table.to_csv(p, index=False)
    return paths


def read_table(path) -> pd.DataFrame:
    """An episode table from a ``.parquet``/``.csv`` file, or a folder holding
    ``episodes.parquet`` (a rollout or sweep output)."""
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        for name in ("episodes.parquet", "episodes.csv"):
            if (p / name).is_file():
                p = p / name
                break
        else:
            raise RolloutError(f"{str(path)!r} holds no episodes.parquet or episodes.csv")
    if not p.is_file():
        raise RolloutError(f"episode table {str(path)!r} does not exist")
    if p.suffix not in (".parquet", ".csv"):
        raise RolloutError(f"episode table {str(path)!r} must be .parquet or .csv")
    try:
        if p.suffix == ".parquet":
            table = pd.read_parquet(p)
        else:
            table = pd.read_csv(p, keep_default_na=False, na_values=[""])
    except Exception as e:  # the reader's own message (pyarrow's or pandas') says what it could not parse
        raise RolloutError(f"episode table {str(p)!r} cannot be read as {p.suffix[1:]}: "
                           f"{str(e).strip() or type(e).__name__}") from None
    if p.suffix == ".csv":
        for c in ("failure_phase", "failure_kind", "failure_cause"):
            if c in table.columns:
                table[c] = table[c].fillna("").astype(str)
    missing = [c for c in ("task", "speed", "success", "outcome") if c not in table.columns]
    if missing:
        raise RolloutError(f"episode table {str(path)!r} lacks the column(s) {missing}")
    return table
