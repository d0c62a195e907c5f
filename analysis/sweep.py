"""Sweeps: a grid of task episodes (speed x delay x mode x task x any field), resumable.

A ``SweepGrid`` lists the axes; its ``specs()`` are every combination times
the seeds (``rtvla.analysis.rollout.EpisodeSpec``). ``sweep(grid, out)`` runs
the ones not yet in the store under ``out`` in worker processes and writes
the combined tables.

The store (``out/episodes/``) holds **one JSON file per finished episode**,
named by the hash of its key (``EpisodeSpec.key_id``: the grid values and the
seed, nothing about the machine or process that ran it) and written
atomically (a temporary file, fsync'd, renamed into place, the folder
fsync'd) the moment the episode finishes. So:

- a sweep stopped halfway (Ctrl-C, kill, power loss) loses at most the
  episodes that were running; rerun it with the same ``out`` and only the
  episodes without a file run;
- a file that cannot be read back (truncated, not JSON, a key that does not
  hash to its name) is ignored, so that episode is run again and the file
  replaced;
- several machines can share one store (a shared folder) or each fill
  their own and have the folders copied together: names never collide, and
  ``shard=(i, m)`` runs the i-th of m disjoint parts of a grid.

File format: ``{"key": {...}, "row": {...}, "finished_utc": ISO time, "host":
name}``, with nan written as null. ``out/sweep.json`` records the overrides
(``--set``) the store was made with: a rerun with other overrides is
refused, since its keys would name different episodes the same.

At the end (also after a partial run) ``sweep`` writes ``out/episodes.parquet``
(every episode of the grid found in the store, one row each, columns of
``rtvla.analysis.rollout``) and ``out/summary.parquet`` + ``out/summary.csv``
(one row per grid point: ``SUMMARY_COLUMNS``).
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import itertools
import json
import os
import socket
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.figures import write_figures
from rtvla.analysis.ray_backend import check_installed, run_specs_ray
from rtvla.analysis.rollout import (EpisodeSpec, RolloutError, build_scenario, canonical_overrides, check_delay_scale,
                                    check_mode, check_overrides, check_plant, check_speed, check_workers, order_columns,
                                    parse_value, resolve_task, run_specs)
from rtvla.diagrams.logs import json_safe

SUMMARY_COLUMNS = ("episodes", "successes", "success_rate", "running", "median_cycle_time", "failures_precise",
                   "median_failure_progress", "top_failure_phase", "top_failure_cause", "completed",
                   "interventions_per_episode", "median_episode_time", "limit_violations")
STORE_VERSION = 1


# ------------------------------------------------------------------ the grid

@dataclass(frozen=True)
class SweepGrid:
    """The axes of a sweep.

    Args:
        tasks: task names or their named scenarios.
        speeds: speed factors (> 0).
        delay_scales: multipliers of ``rtvla.analysis.rollout.DELAY_FIELDS``.
        modes: executor modes.
        fields: ``((dotted scenario field, (v1, v2, ...)), ...)``: more axes.
        episodes: seeds ``0 .. episodes-1`` at every grid point (or ``seeds``).
        seeds: the seeds, instead of ``episodes``.
        plant: ``arm`` or ``lag``, for every episode.
        overrides: YAML text on top of each task's scenario (``--set``).
    """

    tasks: tuple
    speeds: tuple
    delay_scales: tuple = (1.0,)
    modes: tuple = ("rtc",)
    fields: tuple = ()
    episodes: int | None = 10
    seeds: tuple | None = None
    plant: str = "arm"
    overrides: str = ""

    def __post_init__(self):
        def axis(name, values, check):
            values = tuple(values)
            if not values:
                raise RolloutError(f"the {name} axis has no values")
            out = tuple(check(v) for v in values)
            if len(set(out)) != len(out):
                raise RolloutError(f"the {name} axis repeats a value: {list(values)}")
            return out

        object.__setattr__(self, "tasks", axis("task", self.tasks, lambda t: resolve_task(t)[0]))
        object.__setattr__(self, "speeds", axis("speed", self.speeds, check_speed))
        object.__setattr__(self, "delay_scales", axis("delay scale", self.delay_scales, check_delay_scale))
        object.__setattr__(self, "modes", axis("mode", self.modes, check_mode))
        fields = []
        for path, values in self.fields:
            fields.append((path, axis(f"grid field {path!r}", values, lambda v, p=path: parse_value(p, v))))
        if len({p for p, _ in fields}) != len(fields):
            raise RolloutError(f"a grid field is given twice: {[p for p, _ in fields]}")
        object.__setattr__(self, "fields", tuple(fields))
        object.__setattr__(self, "plant", check_plant(self.plant))
        object.__setattr__(self, "overrides", check_overrides(self.overrides))
        if self.seeds is None:
            e = self.episodes
            if isinstance(e, bool) or not isinstance(e, (int, np.integer)) or e < 1:
                raise RolloutError(f"episodes must be an integer >= 1, got {e!r}")
            object.__setattr__(self, "seeds", tuple(range(int(e))))
        else:
            seeds = tuple(self.seeds)
            if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0 for s in seeds):
                raise RolloutError(f"seeds must be integers >= 0 (and at least one), got {list(seeds)}")
            object.__setattr__(self, "seeds", tuple(int(s) for s in seeds))

    @property
    def axis_columns(self) -> list:
        """The table columns that identify a grid point (the key without the seed)."""
        return ["task", "speed", "mode", "plant", "delay_scale"] + [p for p, _ in self.fields]

    def points(self) -> list:
        """One seed-0 ``EpisodeSpec`` per grid point, in grid order."""
        out = []
        names = [p for p, _ in self.fields]
        for task, speed, scale, mode, *values in itertools.product(
                self.tasks, self.speeds, self.delay_scales, self.modes, *[v for _, v in self.fields]):
            out.append(EpisodeSpec(task, speed, mode, 0, self.plant, scale, tuple(zip(names, values)),
                                   self.overrides))
        return out

    def specs(self) -> list:
        """Every episode: each grid point times each seed."""
        from dataclasses import replace

        return [replace(p, seed=seed) for p in self.points() for seed in self.seeds]


def parse_shard(text: str) -> tuple:
    """``"I/M"`` -> ``(I, M)`` with 0 <= I < M."""
    try:
        i, m = (int(x) for x in text.split("/"))
    except ValueError:
        raise RolloutError(f"shard must be I/M (e.g. 0/4), got {text!r}") from None
    if not (m >= 1 and 0 <= i < m):
        raise RolloutError(f"shard I/M needs 0 <= I < M, got {text!r}")
    return i, m


def in_shard(spec: EpisodeSpec, shard) -> bool:
    """Whether ``spec`` belongs to part ``shard = (i, m)`` (by its key hash, so
    every machine agrees without talking to the others)."""
    if shard is None:
        return True
    i, m = shard
    return int(spec.key_id(), 16) % m == i


# ----------------------------------------------------------------- the store

class EpisodeStore:
    """One JSON file per finished episode under ``root/episodes/`` (see the
    module docstring).

    Args:
        root: the sweep's output folder (created if needed).
        overrides: the sweep's ``--set`` YAML; must match the store's.
    """

    def __init__(self, root, overrides: str = ""):
        self.root = Path(root)
        self.dir = self.root / "episodes"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.broken: list = []  # files found unreadable by the last ``load``
        manifest = self.root / "sweep.json"
        mine = {"store_version": STORE_VERSION, "overrides": overrides or ""}
        if manifest.is_file():
            try:
                theirs = json.loads(manifest.read_text())
            except ValueError:
                theirs = None
            if not isinstance(theirs, dict):
                raise RolloutError(f"{manifest} is not a sweep manifest; use another --out")
            for k in mine:
                if k == "overrides":  # the same values, however they are written
                    same = (isinstance(theirs.get(k), str)
                            and canonical_overrides(theirs[k]) == canonical_overrides(mine[k]))
                else:
                    same = theirs.get(k) == mine[k]
                if not same:
                    raise RolloutError(f"{self.root} holds a sweep made with {k} {theirs.get(k)!r}; this one has "
                                       f"{mine[k]!r}: use another --out (or the same {k})")
        else:
            _atomic_write(manifest, json.dumps(mine, indent=1) + "\n")

    def path(self, spec: EpisodeSpec) -> Path:
        return self.dir / f"{spec.key_id()}.json"

    def put(self, spec: EpisodeSpec, row: dict) -> Path:
        """Store ``row`` as the result of ``spec``, durably, now."""
        record = {"key": spec.key(), "row": json_safe(row),
                  "finished_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                  "host": socket.gethostname()}
        path = self.path(spec)
        _atomic_write(path, json.dumps(record, allow_nan=False) + "\n")
        return path

    def load(self) -> dict:
        """``{key_id: row}`` of every readable episode file; unreadable ones are
        listed in ``self.broken`` and otherwise ignored (their episode runs again)."""
        import hashlib

        out, self.broken = {}, []
        for p in sorted(self.dir.glob("*.json")):
            try:
                record = json.loads(p.read_text())
                key, row = record["key"], record["row"]
                text = json.dumps(key, sort_keys=True, separators=(",", ":"))
                if hashlib.sha1(text.encode()).hexdigest()[:20] != p.stem or not isinstance(row, dict):
                    raise ValueError("key does not match the file name")
            except (ValueError, KeyError, TypeError, OSError):
                self.broken.append(p)
                continue
            out[p.stem] = row
        return out


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the
    whole new one, and the new one survives a crash once this returns."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # a file system that cannot fsync a folder
        pass


# --------------------------------------------------------------- the tables

def rows_table(rows: list) -> pd.DataFrame:
    """A DataFrame from stored rows: nulls back to nan, columns in order."""
    table = pd.DataFrame(rows)
    for c in table.columns:
        if table[c].dtype == object:
            values = table[c].dropna()
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                table[c] = pd.to_numeric(table[c], errors="coerce").astype(float)
    for c in ("failure_phase", "failure_kind", "failure_cause"):
        if c in table.columns:
            table[c] = table[c].fillna("").astype(str)
    return order_columns(table)


def summary_table(table: pd.DataFrame, by: list) -> pd.DataFrame:
    """One row per grid point (the columns ``by``): ``SUMMARY_COLUMNS``.

    ``success_rate`` is successes / episodes; ``running`` counts the episodes
    the monitor had not judged when ``duration`` ran out; ``median_cycle_time`` over the
    successes (nan without any); ``failures_precise`` the fraction of the
    failures that happened in a bottleneck phase (precise, contact, grasp);
    ``median_failure_progress`` where in the task the failures happened;
    with interventions (``task.interventions``) ``completed`` counts the
    episodes that passed every phase, ``interventions_per_episode`` is the
    mean count, ``median_episode_time`` the median of the completed
    episodes' times with the interventions' cost (without: 0 and the
    successes' cycle time); ``limit_violations`` the servo ticks, summed over
    the episodes, whose command broke the arm's limits (nan for episodes
    stored before that column existed)."""
    rows = []
    for values, g in table.groupby(by, sort=True, dropna=False):
        values = values if isinstance(values, tuple) else (values,)
        ok = g["success"].astype(bool)
        failed = g[g["outcome"] == "failure"]
        rows.append(dict(zip(by, values)) | {
            "episodes": len(g),
            "successes": int(ok.sum()),
            "success_rate": float(ok.mean()),
            "running": int((g["outcome"] == "running").sum()),
            "median_cycle_time": float(g.loc[ok, "cycle_time"].median()) if ok.any() else float("nan"),
            "failures_precise": float(failed["failure_precise"].astype(bool).mean()) if len(failed) else float("nan"),
            "median_failure_progress": float(failed["failure_progress"].median()) if len(failed) else float("nan"),
            "top_failure_phase": failed["failure_phase"].mode().iloc[0] if len(failed) else "",
            "top_failure_cause": failed["failure_cause"].mode().iloc[0] if len(failed) else "",
            "completed": int(g["completed"].astype(bool).sum()) if "completed" in g else int(ok.sum()),
            "interventions_per_episode": float(g["n_interventions"].mean()) if "n_interventions" in g else 0.0,
            "median_episode_time": (float(g.loc[g["completed"].astype(bool), "episode_time"].median())
                                    if "completed" in g and g["completed"].astype(bool).any() else float("nan")),
            "limit_violations": (int(g["limit_violations"].sum())
                                 if "limit_violations" in g and g["limit_violations"].notna().all() else float("nan")),
        })
    return pd.DataFrame(rows, columns=list(by) + list(SUMMARY_COLUMNS))


@dataclass
class SweepResult:
    """What ``sweep`` did.

    Attributes:
        table: every episode of the grid in the store (one row each).
        summary: one row per grid point (``summary_table``).
        n_total: episodes in the grid (in the shard, if one was given).
        n_skipped: of those, already in the store before this run.
        n_run: run (and stored) by this call.
        n_broken: unreadable store files found (their episodes were run again).
        missing: grid episodes still not in the store (e.g. after an interrupt).
        paths: ``{name: path}`` of the tables (and figures) written.
        figure_error: why the figures were not drawn, or "".
    """

    table: pd.DataFrame
    summary: pd.DataFrame
    n_total: int
    n_skipped: int
    n_run: int
    n_broken: int
    missing: int
    paths: dict = field(default_factory=dict)
    figure_error: str = ""


def sweep(grid: SweepGrid, out, jobs: int | None = None, max_tasks_per_child: int = 4, shard=None,
          progress: bool = True, figures: bool = False, backend: str = "local",
          address: str | None = None, worker=None) -> SweepResult:
    """Run every episode of ``grid`` that the store under ``out`` lacks, storing
    each as it finishes, then write the combined tables.

    Args:
        grid: the axes.
        out: the sweep's folder (store, tables, figures).
        jobs: worker processes; default ``os.cpu_count()``.
        max_tasks_per_child: episodes per worker before it is replaced.
        shard: ``(i, m)``: only the i-th of m parts of the grid (``in_shard``).
        progress: one tqdm bar (stderr) over all episodes of the grid.
        figures: once every episode has run, also draw the figures of
            ``rtvla.analysis.figures`` into ``out/figures/``; if the grid
            leaves them ambiguous (e.g. no ``rtc`` among several modes), the
            reason is in ``SweepResult.figure_error`` (draw them with
            ``rtvla figures OUT --where ...``).
        backend: ``local`` (a process pool) or ``ray`` (Ray tasks,
            ``rtvla.analysis.ray_backend``): the same store and rows.
        address: ``ray`` only: an existing cluster's address (default: a
            local Ray of ``jobs`` CPUs).
        worker: runs one episode (``run_specs``'s ``worker``); e.g. one that
            also records each chunk (``rtvla.analysis.speed_dataset``).

    Returns:
        A ``SweepResult``. If the run is interrupted or an episode raises, the
        tables are still written for what is in the store, then the exception
        propagates.
    """
    if backend not in ("local", "ray"):
        raise RolloutError(f"backend must be 'local' or 'ray', got {backend!r}")
    if address and backend != "ray":
        raise RolloutError("an address is for backend 'ray'")
    if worker is not None and backend == "ray":
        raise RolloutError("an episode worker of its own (e.g. --chunks) runs on backend 'local' only")
    if backend == "ray":

        check_installed()
        if worker is not None:
            raise RolloutError("a sweep with its own episode worker (e.g. --chunks) runs on the local backend only")
        runner = functools.partial(run_specs_ray, address=address)
        if jobs is None and not address:
            jobs = os.cpu_count() or 1
    else:
        runner = functools.partial(run_specs, worker=worker)
        jobs = (os.cpu_count() or 1) if jobs is None else jobs
    check_workers(1 if jobs is None else jobs, max_tasks_per_child)  # None: the cluster's CPUs
    # Every grid point is built once here, so that a bad value fails before
    # any worker starts, naming the field.
    for point in grid.points():
        build_scenario(point)
    store = EpisodeStore(out, grid.overrides)
    specs = [s for s in grid.specs() if in_shard(s, shard)]
    done = store.load()
    n_broken = len(store.broken)
    todo = [s for s in specs if s.key_id() not in done]
    n_run = 0
    result = None
    try:
        for spec, row in runner(todo, jobs, max_tasks_per_child, on_row=store.put, progress=progress,
                                desc="sweep", done_before=len(specs) - len(todo)):
            done[spec.key_id()] = row
            n_run += 1
    finally:
        # Also when interrupted: the tables of what is in the store.
        result = _finish(grid, specs, done, Path(out), len(specs) - len(todo), n_run, n_broken)
    if figures and len(result.table):
        try:
            result.paths.update(write_figures(result.table, Path(out) / "figures"))
        except RolloutError as e:
            result.figure_error = str(e)
    return result


TABLES_STATUS = "tables.json"  # beside the tables: the grid that made them and how many of its episodes they hold


def tables_status(folder) -> dict | None:
    """The status ``_finish`` wrote beside a sweep's tables (None if there is none):
    ``grid`` (the grid's fields), ``episodes_in_grid``, ``episodes_in_tables``, ``complete``."""
    path = Path(folder) / TABLES_STATUS
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _grid_fields(grid) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(grid), default=list))


def _finish(grid, specs, done, out: Path, n_skipped, n_run, n_broken) -> SweepResult:
    rows = [done[s.key_id()] for s in specs if s.key_id() in done]
    paths = {}
    table = rows_table(rows) if rows else pd.DataFrame()
    before = tables_status(out)
    if len(table) and before is not None and before.get("grid") != _grid_fields(grid):
        print(f"sweep: warning: {out}'s tables were written by another grid; they are replaced by this "
              f"grid's (the store keeps the episodes of both)", file=sys.stderr)
    if len(table) and len(rows) < len(specs):
        print(f"sweep: warning: the tables hold {len(rows)} of the grid's {len(specs)} episodes (the sweep "
              f"stopped early); rerun the same command to finish them", file=sys.stderr)
    if len(table):
        table = table.sort_values(grid.axis_columns + ["seed"], kind="stable").reset_index(drop=True)
        summary = summary_table(table, grid.axis_columns)
        paths["episodes"] = out / "episodes.parquet"
        table.to_parquet(paths["episodes"], index=False)
        paths["summary"] = out / "summary.parquet"
        summary.to_parquet(paths["summary"], index=False)
        paths["summary_csv"] = out / "summary.csv"
        summary.to_csv(paths["summary_csv"], index=False)
        (out / TABLES_STATUS).write_text(json.dumps(
            {"grid": _grid_fields(grid), "episodes_in_grid": len(specs), "episodes_in_tables": len(rows),
             "complete": len(rows) == len(specs)}, indent=1))
    else:
        summary = pd.DataFrame(columns=grid.axis_columns + list(SUMMARY_COLUMNS))
    return SweepResult(table=table, summary=summary, n_total=len(specs), n_skipped=n_skipped, n_run=n_run,
                       n_broken=n_broken, missing=len(specs) - len(rows), paths=paths)
