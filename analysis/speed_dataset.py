"""Per-chunk datasets for the speed models: every chunk of seeded rollouts,
its features and its episode's outcome.

``record_episode(spec, chunk_dir)`` runs one episode like
``rtvla.analysis.rollout.run_episode`` (and returns the same row) and also
writes ``chunk_dir/<spec.key_id()>.parquet``: one row per chunk the executor
accepted. It is a ``worker`` for ``run_specs`` / ``sweep`` (``rtvla sweep
--chunks``), so a collection is a resumable sweep: the chunk file is written
(atomically) before the episode's row is stored, so an episode in the store
has its chunk file.

Columns of a chunk file (``CHUNK_COLUMNS``, then ``f_<name>`` for every
``rtvla.models.speed.features.FEATURE_NAMES``):

- ``task``, ``seed``, ``speed`` (the episode's ``speed.factor``);
- ``chunk_id``; ``t_request``, ``t_start``, ``t_answer`` (s, robot time);
  ``s_start`` (s, demonstration time of waypoint 0);
- ``factor``: the mean speed factor the adapter gave the chunk's steps;
- ``feature_version``: ``FEATURE_VERSION`` of the ``f_*`` columns;
- ``outcome`` (``success``, ``failure``, ``running``), ``success`` (bool),
  ``failure_time`` (s, nan without), ``failure_s`` (s, the plan's
  demonstration time when the task failed, nan without), ``demo_time`` (s,
  the task's demonstration length).

``load_chunks(folder)`` reads every chunk file of a sweep folder into one table.
"""

from __future__ import annotations

import functools
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.analysis.rollout import EpisodeSpec, RolloutError, build_scenario, episode_row
from rtvla.diagrams.closed_loop import run
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.tasks import get_task
from rtvla.models.speed.features import FEATURE_NAMES, FEATURE_VERSION, chunk_features

CHUNK_COLUMNS = ("task", "seed", "speed", "chunk_id", "t_request", "t_start", "t_answer", "s_start", "factor",
                 "feature_version", "outcome", "success", "failure_time", "failure_s", "demo_time")
FEATURE_COLUMNS = tuple(f"f_{n}" for n in FEATURE_NAMES)


@functools.cache
def _kinematics():
    # One per worker process: building it costs a MultibodyPlant.
    return ToolKinematics()


def chunk_rows(spec: EpisodeSpec, splices: list, row: dict, demo_time: float) -> pd.DataFrame:
    """The chunk table (module docstring) of one episode from its splice log and row."""
    kin = _kinematics()
    failure_s = row["failure_progress"] * demo_time if row["outcome"] == "failure" else float("nan")
    recs, feats = [], []
    for rec in splices:
        tc = rec.get("timed_chunk")
        if tc is None or rec.get("rejected"):
            continue
        c = tc.chunk
        recs.append((spec.task, spec.seed, spec.speed, c.chunk_id, c.t_request, c.t_start, c.t_answer, c.s_start,
                     float(np.mean(tc.speed_factors)), FEATURE_VERSION, row["outcome"], bool(row["success"]),
                     float(row["failure_time"]), float(failure_s), float(demo_time)))
        feats.append(chunk_features(c, kin))
    table = pd.DataFrame(recs, columns=list(CHUNK_COLUMNS))
    f = np.array(feats).reshape(len(feats), len(FEATURE_NAMES))
    for i, name in enumerate(FEATURE_COLUMNS):
        table[name] = f[:, i]
    return table


def record_episode(spec: EpisodeSpec, chunk_dir) -> dict:
    """Run ``spec``'s episode, write its chunk file into ``chunk_dir``, return its row."""
    result = run(build_scenario(spec))
    row = episode_row(spec, result.summary, result.log)
    table = chunk_rows(spec, result.splices, row, get_task(spec.task).demo_time)
    out = Path(chunk_dir)
    out.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out, suffix=".tmp")
    os.close(fd)
    table.to_parquet(tmp, index=False)
    os.replace(tmp, out / f"{spec.key_id()}.parquet")
    return row


def load_chunks(folder) -> pd.DataFrame:
    """Every chunk of the sweep in ``folder`` (its ``chunks/*.parquet``), one
    table; a ``RolloutError`` naming the folder if there are none, or if a
    file holds another feature version."""
    folder = Path(folder)
    files = sorted((folder / "chunks").glob("*.parquet"))
    if not files:
        raise RolloutError(f"{str(folder)!r} holds no chunk files (chunks/*.parquet): collect with "
                           f"`rtvla sweep ... --chunks --out {folder}`")
    tables = [pd.read_parquet(f) for f in files]
    table = pd.concat([t for t in tables if len(t)], ignore_index=True)
    versions = sorted(set(table["feature_version"].unique()))
    if versions != [FEATURE_VERSION]:
        raise RolloutError(f"{str(folder)!r}: chunk files of feature version(s) {versions}, this rtvla computes "
                           f"version {FEATURE_VERSION}: recollect")
    return table
