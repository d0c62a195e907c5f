"""Throttle data collection in days (paper, section 5.2): ``rtvla collect``.

Each day, a (simulated) person drives the throttle over ``episodes``
episodes of one task (``rtvla.systems.world.throttle_operator``), learning
after each one (``rtvla.models.operator.learn``) and shown each episode's
time against the day's target; a failure is an intervention and the
episode goes on (``task.interventions``). Then the labels in a window around
each failure are dropped (``failure_window_mask``), a regression speed model
(``rtvla.models.speed.regression``) is trained on every day so far, and it
is deployed as the next day's base: day ``d + 1`` runs ``speed: {kind:
learned, model: models/day<d>.pt}`` and the throttle moves the speed by at
most ``bound`` either way relative to it, under the absolute ``speed.cap``.
Day 0's base is the uniform ``base_speed``.

Every episode runs the full chain on the LagPlant (``FULL_CHAIN``: retimer
``accel_sqp``, the MPC, delay compensation) unless ``plant`` says ``arm``.

Seeds: episode ``e`` of day ``d`` has seed ``collection_seed(d, e)`` =
``COLLECTION_SEED_BASE + 1000 d + e`` (10 000 and up), disjoint from the
held-out evaluation seeds 0..99 (and anything below 10 000).

The folder (``out``), written as it goes so that a stopped collection
resumes where it stopped (rerun the same command; another configuration on
the same folder is refused):

- ``collect.json``: the configuration.
- ``day<d>/episodes/<e>.json``: one file per finished episode (atomic): its
  row (the columns of ``rtvla.analysis.rollout``), the operator's memory
  before and after, the day's target.
- ``day<d>/chunks/<key>.parquet``: the episode's chunks
  (``rtvla.analysis.speed_dataset``: features and the factor each ran at).
- ``day<d>/episodes.parquet``: the day's rows, plus ``day``, ``episode``,
  ``target`` (s), ``beat_target`` (bool).
- ``day<d>/labels.parquet``: the day's dataset, one row per chunk:
  ``speed_dataset``'s columns (``factor`` is the label: the slowest factor
  of the chunks requested within ``label_window`` after it,
  ``rtvla.models.speed.labels.lookahead_min``; the ``f_*`` features,
  ``feature_version``), then ``factor_run`` (the factor the chunk itself ran
  at: the model's prediction times the throttle, capped), ``day``,
  ``episode``, ``base`` (the day's base model's prediction for the chunk),
  ``throttle`` = ``factor_run / base`` (what the person added), ``dropped``
  (in a failure window: not trained on), ``phase`` (the step the chunk started in, for
  analysis only: never a feature).
- ``models/day<d>.pt``: the regression trained on days 0..d (or the last
  ``train_days`` of them; its file holds
  the training configuration, the days, the rows and the command).
- ``days.csv``: the learning curve, one row per finished day
  (``DAY_COLUMNS``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from pydrake.common.yaml import yaml_load
from tqdm import tqdm

from rtvla.analysis.rollout import (EpisodeSpec, RolloutError, _merge, _worker_init, build_scenario, check_plant,
                                    intervention_list, resolve_task)
from rtvla.analysis.speed_dataset import FEATURE_COLUMNS, record_episode
from rtvla.analysis.sweep import _atomic_write, rows_table
from rtvla.diagrams.logs import json_safe
from rtvla.models.operator import OperatorMemory, daily_target, learn
from rtvla.models.speed.labels import lookahead_min
from rtvla.models.speed.load import load_speed_model
from rtvla.models.speed.regression import RegressionConfig, train
from rtvla.models.tasks import get_task

COLLECTION_SEED_BASE = 10_000
FULL_CHAIN = {"retimer": {"method": "accel_sqp"}, "command": {"kind": "mpc"}, "policy": {"compensate_delays": True}}
DAY_COLUMNS = ("day", "episodes", "completed", "successes", "interventions_per_episode", "mean_episode_time",
               "median_episode_time", "target", "beat_target", "mean_factor", "mean_throttle", "labels",
               "labels_dropped", "train_rows", "train_loss")
CONFIG_VERSION = 1
# The label look-ahead (s): a chunk's own execution, about one request
# period (0.15 s on the default policy): the chunk and the one after it.
# Adding the operator's reaction time (0.45 s) slowed every step, not only
# the ends of fast ones (docs/results/speed_learning.md).
LABEL_WINDOW = 0.15


def _number(v) -> float:
    """A stored number (JSON null is nan; an unbeaten first target, inf, is stored as null too)."""
    return math.nan if v is None else float(v)


def collection_seed(day: int, episode: int) -> int:
    """The seed of episode ``episode`` of day ``day`` (module docstring)."""
    if not (0 <= episode < 1000 and day >= 0):
        raise RolloutError(f"collection seeds: day must be >= 0 and episode in 0..999, got {day}, {episode}")
    return COLLECTION_SEED_BASE + 1000 * int(day) + int(episode)


def failure_window_mask(times, failure_times, before: float, after: float) -> np.ndarray:
    """Which labels lie near a failure: ``True`` for each time in ``times``
    within ``[t_f - before, t_f + after]`` of some ``t_f`` in ``failure_times``
    (s; windows closed). The labels just before a failure led to it; those
    just after are the recovery: neither is a speed to learn."""
    if not (math.isfinite(before) and before >= 0 and math.isfinite(after) and after >= 0):
        raise ValueError(f"failure window: before and after must be finite >= 0 s, got {before!r}, {after!r}")
    t = np.asarray(times, float).reshape(-1)
    f = np.asarray(failure_times, float).reshape(-1)
    f = f[np.isfinite(f)]
    if not f.size:
        return np.zeros(t.size, dtype=bool)
    d = t[:, None] - f[None, :]
    return np.any((d >= -before) & (d <= after), axis=1)


@dataclass(frozen=True)
class CollectConfig:
    """A collection (``rtvla collect``'s arguments).

    Args:
        task: a task or its named scenario.
        days: how many days.
        episodes: episodes per day.
        plant: ``lag`` or ``arm``.
        base_speed: day 0's uniform base (x demonstration).
        cap: ``speed.cap``, the absolute cap (x demonstration).
        bound: ``throttle.bound``, the throttle's range relative to the model.
        window_before, window_after: the failure window (s, robot time).
        train_days: each day's regression is trained on the labels of its
            last ``train_days`` days (0: every day so far).
        label_window: s, robot time: a chunk's label is the slowest factor
            of the chunks requested within this much after it
            (``lookahead_min``); 0: its own factor.
        epochs: the regression's training epochs (``RegressionConfig.epochs``).
        train_seed: the regression's seed.
        overrides: YAML text (a mapping) on top of ``FULL_CHAIN`` for every
            episode (``--set``); the collection's own fields (interventions,
            the throttle, the speed's cap and base) win over it.
    """

    task: str
    days: int
    episodes: int
    plant: str = "lag"
    base_speed: float = 1.0
    cap: float = 4.0
    bound: float = 1.5
    window_before: float = 1.5
    window_after: float = 0.5
    epochs: int = 400
    train_seed: int = 0
    overrides: str = ""
    label_window: float = LABEL_WINDOW
    train_days: int = 0

    def __post_init__(self):
        object.__setattr__(self, "task", resolve_task(self.task)[0])
        check_plant(self.plant)
        for name in ("days", "episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise RolloutError(f"collect: {name} must be an integer >= 1, got {v!r}")
        if isinstance(self.train_days, bool) or not isinstance(self.train_days, int) or self.train_days < 0:
            raise RolloutError(f"collect: train_days must be an integer >= 0 (0: every day), got {self.train_days!r}")
        if self.episodes > 1000:
            raise RolloutError(f"collect: episodes must be <= 1000 a day (seeds), got {self.episodes}")
        for name in ("base_speed", "cap"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise RolloutError(f"collect: {name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.bound) and self.bound > 1):
            raise RolloutError(f"collect: bound must be a finite number > 1, got {self.bound!r}")
        failure_window_mask([], [], self.window_before, self.window_after)
        lookahead_min([], [], self.label_window)
        # Bad overrides fail here, naming the field, before anything runs.
        build_scenario(episode_spec(self, 0, 0, OperatorMemory.fresh(len(get_task(self.task).phases)), None))


def episode_spec(cfg: CollectConfig, day: int, episode: int, memory: OperatorMemory, model: str | None) -> EpisodeSpec:
    """The episode ``episode`` of day ``day``: the full chain, interventions,
    the operator with ``memory``, on the base ``model`` (a file; None: day 0's uniform base)."""
    user = yaml_load(data=cfg.overrides) if cfg.overrides.strip() else {}
    if not isinstance(user, dict):
        raise RolloutError(f"collect: overrides must be a YAML mapping of scenario fields, got {cfg.overrides!r}")
    own = {"task": {"interventions": True},
           "throttle": {"kind": "operator", "bound": cfg.bound, "lever": list(memory.lever), "lead": memory.lead},
           "speed": {"cap": cfg.cap}}
    if model is not None:
        own["speed"].update(kind="learned", model=str(model))
    over = _merge(_merge(FULL_CHAIN, user), own)
    speed = cfg.base_speed if model is None else 1.0  # with a model, speed.factor multiplies its output
    return EpisodeSpec(cfg.task, speed, "rtc", collection_seed(day, episode), cfg.plant, overrides=json.dumps(over))


def base_prediction(model_path, features: np.ndarray, base_speed: float, cap: float) -> np.ndarray:
    """(N,) the base's factor for each chunk: the model's (under ``cap``), or ``base_speed``."""
    if model_path is None:
        return np.full(len(features), min(base_speed, cap))
    return np.minimum(load_speed_model(model_path).predict(features), cap)


class Collection:
    """The folder of one collection (module docstring); ``run()`` fills it."""

    def __init__(self, cfg: CollectConfig, out, progress: bool = True, max_tasks_per_child: int = 4):
        self.cfg, self.out, self.progress = cfg, Path(out), progress
        self.max_tasks_per_child = max_tasks_per_child
        self.out.mkdir(parents=True, exist_ok=True)
        manifest = self.out / "collect.json"
        mine = {"config_version": CONFIG_VERSION, **dataclasses.asdict(cfg)}
        if manifest.is_file():
            theirs = json.loads(manifest.read_text())
            theirs.setdefault("label_window", 0.0)  # folders from before the look-ahead: labels as they ran
            theirs.setdefault("train_days", 0)
            if theirs != mine:
                diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
                if diff != ["days"]:  # more days on the same collection is a resume
                    raise RolloutError(f"{self.out} holds a collection made with other settings ({', '.join(diff)}): "
                                       f"use another --out")
        _atomic_write(manifest, json.dumps(mine, indent=1) + "\n")

    @classmethod
    def read(cls, out) -> "Collection":
        """The collection in the folder ``out``, to read (nothing is written)."""
        manifest = Path(out) / "collect.json"
        if not manifest.is_file():
            raise RolloutError(f"{str(out)!r} is not a collection (no collect.json): rtvla collect --out {out}")
        settings = json.loads(manifest.read_text())
        settings.pop("config_version", None)
        settings.setdefault("label_window", 0.0)
        settings.setdefault("train_days", 0)
        self = cls.__new__(cls)
        self.cfg, self.out, self.progress, self.max_tasks_per_child = CollectConfig(**settings), Path(out), False, 4
        return self

    # ------------------------------------------------------------ layout
    def day_dir(self, day: int) -> Path:
        return self.out / f"day{day}"

    def model_path(self, day: int) -> Path:
        return self.out / "models" / f"day{day}.pt"

    def episode_file(self, day: int, episode: int) -> Path:
        return self.day_dir(day) / "episodes" / f"{episode:03d}.json"

    def finished(self, day: int) -> list:
        """The stored episode records of ``day``, in order, up to the first missing one."""
        out = []
        for e in range(self.cfg.episodes):
            p = self.episode_file(day, e)
            try:
                out.append(json.loads(p.read_text()))
            except (OSError, ValueError):
                break
        return out

    # ------------------------------------------------------------ the loop
    def run(self) -> pd.DataFrame:
        """Run (or resume) every day; return the learning curve (``days.csv``)."""
        cfg = self.cfg
        todo = sum(cfg.episodes - len(self.finished(d)) for d in range(cfg.days))
        bar = tqdm(total=cfg.days * cfg.episodes, initial=cfg.days * cfg.episodes - todo, unit="ep",
                   desc=f"collect {cfg.task}", file=sys.stderr, disable=not self.progress, dynamic_ncols=True)
        pool = None
        try:
            memory = OperatorMemory.fresh(self._num_steps())
            previous_times: list = []
            for day in range(cfg.days):
                done = self.finished(day)
                if len(done) < cfg.episodes or not self.model_path(day).is_file():
                    if pool is None and len(done) < cfg.episodes:
                        pool = multiprocessing.get_context("spawn").Pool(
                            1, initializer=_worker_init, initargs=(os.getpid(),),
                            maxtasksperchild=self.max_tasks_per_child)
                    memory = self._run_day(day, done, memory, previous_times, pool, bar)
                else:
                    memory = OperatorMemory.from_dict(done[-1]["memory_after"])
                previous_times = [_number(r["row"]["episode_time"]) for r in self.finished(day)]
        finally:
            bar.close()
            if pool is not None:
                pool.close()
                pool.join()
        return self.learning_curve()

    def _num_steps(self) -> int:
        return len(get_task(self.cfg.task).phases)

    def _run_day(self, day, done, memory, previous_times, pool, bar) -> OperatorMemory:
        cfg = self.cfg
        task = get_task(cfg.task)
        ends = task.phase_ends()
        starts = np.concatenate([[0.0], ends[:-1]])
        model = self.model_path(day - 1) if day > 0 else None
        if done:
            memory = OperatorMemory.from_dict(done[-1]["memory_after"])
        target = _number(done[0]["target"]) if done else daily_target(previous_times)
        chunk_dir = self.day_dir(day) / "chunks"
        for e in range(len(done), cfg.episodes):
            bar.set_description_str(f"collect {cfg.task} day {day}")
            spec = episode_spec(cfg, day, e, memory, model)
            row = pool.apply(record_episode, (spec,), {"chunk_dir": str(chunk_dir)})
            if not math.isfinite(target):  # the first day: the first episode sets it
                target = daily_target([], row["episode_time"])
            # What the person saw go wrong: the step and how far along the task (demonstration time).
            names = [ph.name for ph in task.phases]
            failures = [(names.index(p), s * task.demo_time)
                        for p, s in zip(intervention_list(row, "intervention_phases"),
                                        intervention_list(row, "intervention_progress"))]
            after = learn(memory, failures, starts, ends, row["episode_time"], target)
            record = {"day": day, "episode": e, "key": spec.key_id(), "target": target,
                      "memory_before": memory.as_dict(), "memory_after": after.as_dict(), "row": row}
            path = self.episode_file(day, e)
            path.parent.mkdir(parents=True, exist_ok=True)
            _atomic_write(path, json.dumps(json_safe(record), allow_nan=False) + "\n")
            memory = after
            bar.set_postfix_str(f"time {row['episode_time']:.1f}s target {target:.1f}s "
                                f"interventions {row['n_interventions']}", refresh=False)
            bar.update(1)
        self._finish_day(day, model)
        return memory

    def _finish_day(self, day: int, model) -> None:
        """The day's tables, then the regression on days 0..day."""
        cfg = self.cfg
        task = get_task(cfg.task)
        records = self.finished(day)
        rows = rows_table([dict(r["row"], day=day, episode=r["episode"], target=_number(r["target"])) for r in records])
        rows["beat_target"] = rows["episode_time"] <= rows["target"]
        rows.to_parquet(self.day_dir(day) / "episodes.parquet", index=False)
        labels = []
        for r in records:
            chunks = pd.read_parquet(self.day_dir(day) / "chunks" / f"{r['key']}.parquet")
            row = r["row"]
            fails = intervention_list(row, "intervention_times")
            if not row["completed"]:  # it ended unfinished: what led there is no speed to learn either
                fails.append(_number(row["duration"]))
            chunks["day"], chunks["episode"] = day, r["episode"]
            chunks = chunks.sort_values("t_request", kind="stable").reset_index(drop=True)
            chunks["dropped"] = failure_window_mask(chunks["t_answer"], fails, cfg.window_before, cfg.window_after)
            chunks["factor_run"] = chunks["factor"]
            chunks["factor"] = lookahead_min(chunks["t_request"], chunks["factor_run"], cfg.label_window)
            labels.append(chunks)
        labels = pd.concat(labels, ignore_index=True)
        labels["base"] = base_prediction(model, labels[list(FEATURE_COLUMNS)].to_numpy(), cfg.base_speed, cfg.cap)
        labels["throttle"] = labels["factor_run"] / labels["base"]
        labels["phase"] = [task.phases[task.phase_at(s)].name for s in labels["s_start"]]
        labels.to_parquet(self.day_dir(day) / "labels.parquet", index=False)

        self.train_day(day)

    def train_day(self, day: int, train_days: int | None = None, out=None) -> Path:
        """Train the regression of ``day`` on the labels of its last ``train_days`` days
        (``None``: the collection's ``train_days``; 0: every day so far) and save it
        to ``out`` (default ``models/day<day>.pt``); returns the path."""
        cfg = self.cfg
        k = cfg.train_days if train_days is None else int(train_days)
        days = list(range(max(0, day - k + 1) if k else 0, day + 1))
        data = pd.concat([pd.read_parquet(self.day_dir(d) / "labels.parquet") for d in days], ignore_index=True)
        kept = data[~data["dropped"] & np.isfinite(data["factor"]) & (data["factor"] > 0)]
        config = RegressionConfig(epochs=cfg.epochs, seed=cfg.train_seed)
        net = train(kept[list(FEATURE_COLUMNS)].to_numpy(), kept["factor"].to_numpy(), config=config)
        return net.save(out or self.model_path(day), training={
            "data": f"throttle collection, task {cfg.task}, days {days[0]}..{day}", "days": days,
            "task": cfg.task, "seeds": sorted(int(x) for x in data["seed"].unique()),
            "rows": int(len(kept)), "dropped": int(data["dropped"].sum()), "collect": dataclasses.asdict(cfg),
            "command": f"rtvla collect --task {cfg.task} --days {cfg.days} --episodes {cfg.episodes} ..."
                       if out is None else f"python3 -m rtvla.analysis.speed_retrain {self.out} --day {day} "
                                           f"--train-days {k} --out {out}"})

    # ------------------------------------------------------------ the curve
    def learning_curve(self) -> pd.DataFrame:
        """``days.csv``: one row per finished day (``DAY_COLUMNS``)."""
        out = []
        for day in range(self.cfg.days):
            path = self.day_dir(day) / "labels.parquet"
            if not path.is_file() or not self.model_path(day).is_file():
                break
            rows = pd.read_parquet(self.day_dir(day) / "episodes.parquet")
            labels = pd.read_parquet(path)
            training = load_speed_model(self.model_path(day)).training
            done = rows[rows["completed"]]
            out.append({"day": day, "episodes": len(rows), "completed": int(rows["completed"].sum()),
                        "successes": int(rows["success"].sum()),
                        "interventions_per_episode": float(rows["n_interventions"].mean()),
                        "mean_episode_time": float(done["episode_time"].mean()) if len(done) else math.nan,
                        "median_episode_time": float(done["episode_time"].median()) if len(done) else math.nan,
                        "target": float(rows["target"].iloc[0]), "beat_target": int(rows["beat_target"].sum()),
                        "mean_factor": float(labels["factor_run"].mean() if "factor_run" in labels
                                             else labels["factor"].mean()),
                        "mean_throttle": float(labels["throttle"].mean()), "labels": len(labels),
                        "labels_dropped": int(labels["dropped"].sum()), "train_rows": int(training["rows"]),
                        "train_loss": float(training.get("final_loss", math.nan))})
        table = pd.DataFrame(out, columns=list(DAY_COLUMNS))
        table.to_csv(self.out / "days.csv", index=False)
        return table
