"""Episode logs as pandas DataFrames, and writing them to disk (DESIGN §4).

``log`` -- one row per servo tick:

- ``time`` (s): the tick ``t_k``. A row holds every signal as a sampler sees
  it at ``t_k``, before the updates of that instant (Drake's loggers publish
  then): ``executor.reference`` and ``command.y`` are what the servo samples
  at ``t_k``, ``plant.q`` is where the arm is at ``t_k``, ``proprio.*`` is the
  newest reading that has arrived (stamped ``t_{k-1}``), so the columns of one
  row compare like for like.
- ``<system>.<signal>[<i>]`` for vector signals, ``<system>.<signal>`` for scalars:
  ``plant.q``, ``plant.v`` (true joint position, rad, and velocity, rad/s);
  ``command.y`` (position command, rad); ``executor.reference`` (reference
  ``r_0``, rad), the executor's status fields (``executor.<field>``) and its
  latest request (``executor.request.<field>``, see ``RequestLayout``); ``proprio.stamp``
  and ``proprio.q`` (the delayed joint reading); ``policy.*`` status fields;
  ``camera.*`` (the newest exposure: index, exposure time, stamp, arrival
  time, content).
- ``episode``: the episode number (0 for a single run).

``chunks`` -- one row per waypoint of every chunk the executor received:
chunk and request ids, request/answer/start times, the splice tick, lateness
and jump at the splice, whether it was rejected and why, the waypoint's step
index, its retimed time ``t`` and demonstration time ``s``, the step duration
that follows it, ``q[i]``, the retiming method, and what the policy saw
(``frame_index``, ``frame_stamp``, ``reading_stamp``).

``frames`` -- one row per camera exposure (taken from the log's ``camera.*``
columns): ``index, t_exposure, stamp, t_available, content[i]``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from rtvla.diagrams.scenario import dump_scenario

_CHUNK_META = ("chunk_id", "request_id", "t_request", "t_answer", "t_start", "t_received",
               "t_splice", "late", "jump", "n_clipped", "rejected")


def log_frame(loop, context, episode: int = 0) -> pd.DataFrame:
    """The logger's records as a DataFrame (schema above)."""
    log = loop.logger.FindLog(context)  # FindLog takes the root context
    df = pd.DataFrame(log.data().T, columns=loop.columns)
    df.insert(0, "time", log.sample_times())
    df["episode"] = episode
    return df


def chunk_table(splice_log: list, episode: int = 0) -> pd.DataFrame:
    """One row per waypoint of every received chunk (rejected ones included)."""
    frames = []
    for rec in splice_log:
        tc = rec.get("timed_chunk")
        meta = {k: rec.get(k, np.nan if k != "rejected" else "") for k in _CHUNK_META}
        if tc is None:
            frames.append(pd.DataFrame([{**meta, "step": -1}]))
            continue
        w = tc.chunk.waypoints
        part = pd.DataFrame(w, columns=[f"q[{i}]" for i in range(w.shape[1])])
        part.insert(0, "step", np.arange(w.shape[0]))
        part.insert(1, "t", tc.times)
        part.insert(2, "s", tc.demo_times)
        part.insert(3, "dt", np.append(tc.step_durations, np.nan))
        part.insert(4, "speed_factor", np.append(tc.speed_factors, np.nan))
        for k, v in reversed(list(meta.items())):
            part.insert(0, k, v)
        part["method"] = tc.method
        # What the policy saw: the frame, and the stamp of the joint reading
        # paired with it (the frame's exposure + t_proprio when compensated).
        part["frame_index"] = tc.chunk.frame_index
        part["frame_stamp"] = tc.chunk.frame_stamp
        part["reading_stamp"] = tc.chunk.reading_stamp
        frames.append(part)
    if not frames:
        return pd.DataFrame(columns=list(_CHUNK_META) + ["step"])
    df = pd.concat(frames, ignore_index=True)
    df["rejected"] = df["rejected"].fillna("").astype(str)
    df["episode"] = episode
    return df


def frame_table(log: pd.DataFrame) -> pd.DataFrame:
    """One row per camera exposure, from the log's ``camera.*`` columns."""
    cols = [c for c in log.columns if c.startswith("camera.")]
    df = log.loc[log["camera.index"] >= 0, cols + ["episode"]].drop_duplicates("camera.index")
    return df.rename(columns=lambda c: c.removeprefix("camera.")).reset_index(drop=True)


def save_episode(result, out_dir) -> dict[str, Path]:
    """Write ``log.parquet``, ``chunks.parquet``, ``frames.parquet``,
    ``scenario.yaml`` and ``summary.json`` into ``out_dir``; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "log": out / "log.parquet",
        "chunks": out / "chunks.parquet",
        "frames": out / "frames.parquet",
        "scenario": out / "scenario.yaml",
        "summary": out / "summary.json",
    }
    result.log.to_parquet(paths["log"], index=False)
    result.chunks.to_parquet(paths["chunks"], index=False)
    result.frames.to_parquet(paths["frames"], index=False)
    paths["scenario"].write_text(dump_scenario(result.scenario))
    paths["summary"].write_text(json.dumps(result.summary, indent=2, sort_keys=True) + "\n")
    return paths
