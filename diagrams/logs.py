"""Episode logs as pandas DataFrames, and writing them to disk (docs/design.md, Data and configuration).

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
    """One row per waypoint of every received chunk (rejected ones included).

    Built column-wise in one go: a DataFrame per chunk and ``concat`` cost
    about a quarter of a task episode's wall time (docs/results/stage_costs.md)."""
    n_joints, any_chunk = 0, False
    for rec in splice_log:
        tc = rec.get("timed_chunk")
        if tc is not None:
            any_chunk, n_joints = True, tc.chunk.num_joints
    if not splice_log:
        return pd.DataFrame(columns=list(_CHUNK_META) + ["step"])
    meta = {k: [] for k in _CHUNK_META}
    cols = {"step": []}
    if any_chunk:
        cols.update({k: [] for k in ("t", "s", "dt", "speed_factor")})
        cols.update({f"q[{i}]": [] for i in range(n_joints)})
        cols.update({k: [] for k in ("method", "frame_index", "frame_stamp", "reading_stamp")})
    nan = np.nan
    for rec in splice_log:
        tc = rec.get("timed_chunk")
        m = 1 if tc is None else tc.chunk.horizon
        for k in _CHUNK_META:
            meta[k].append([rec.get(k, nan if k != "rejected" else "")] * m)
        if tc is None:
            cols["step"].append([-1])
            for k in cols:
                if k != "step":
                    cols[k].append([nan])
            continue
        c = tc.chunk
        cols["step"].append(np.arange(m))
        cols["t"].append(tc.times)
        cols["s"].append(tc.demo_times)
        cols["dt"].append(np.append(tc.step_durations, nan))
        cols["speed_factor"].append(np.append(tc.speed_factors, nan))
        for i in range(n_joints):
            cols[f"q[{i}]"].append(c.waypoints[:, i])
        cols["method"].append([tc.method] * m)
        # What the policy saw: the frame, and the stamp of the joint reading
        # paired with it (the frame's exposure + t_proprio when compensated).
        cols["frame_index"].append([c.frame_index] * m)
        cols["frame_stamp"].append([c.frame_stamp] * m)
        cols["reading_stamp"].append([c.reading_stamp] * m)
    flat = {k: np.concatenate([np.asarray(v, dtype=object if k in ("rejected", "method") else None) for v in vs])
            for k, vs in (meta | cols).items()}
    df = pd.DataFrame(flat)
    for k in df.columns:
        if k not in ("rejected", "method"):
            df[k] = pd.to_numeric(df[k])
    df["rejected"] = df["rejected"].fillna("").astype(str)
    df["episode"] = episode
    return df


def policy_failures(chunks: pd.DataFrame, failures: list) -> pd.DataFrame:
    """``chunks`` with the policy's reason prefixed to the ``rejected`` text of
    each chunk that answered a request the policy failed (``AsyncPolicy.failures``):
    the executor rejects such a chunk for its NaN waypoints, and the reason
    says why they are NaN (the remote answer had no actions, ...)."""
    for f in failures:
        rows = (chunks["request_id"] == f["request_id"]) & (chunks["rejected"] != "") if len(chunks) else []
        if len(chunks) and rows.any():
            chunks.loc[rows, "rejected"] = f"policy {f['kind']}: {f['reason']} -> " + chunks.loc[rows, "rejected"]
    return chunks


def frame_table(log: pd.DataFrame) -> pd.DataFrame:
    """One row per camera exposure, from the log's ``camera.*`` columns."""
    cols = [c for c in log.columns if c.startswith("camera.")]
    df = log.loc[log["camera.index"] >= 0, cols + ["episode"]].drop_duplicates("camera.index")
    return df.rename(columns=lambda c: c.removeprefix("camera.")).reset_index(drop=True)


def json_safe(value):
    """``value`` (a dict, list, tuple or scalar, numpy scalars included) with
    every non-finite float as None, so that it dumps as strict JSON: ``NaN``
    is not JSON, and JSON readers other than Python's (a browser's
    ``JSON.parse``, most languages' parsers) refuse it. In our summaries a
    figure is NaN exactly where it is not defined (no splice, nothing moved),
    and that is what null says."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def save_episode(result, out_dir) -> dict[str, Path]:
    """Write ``log.parquet``, ``chunks.parquet``, ``frames.parquet``,
    ``scenario.yaml`` and ``summary.json`` (strict JSON: null where a figure
    is not defined, see ``json_safe``) into ``out_dir``; return their paths."""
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
    paths["summary"].write_text(json.dumps(json_safe(result.summary), indent=2, sort_keys=True, allow_nan=False)
                                + "\n")
    return paths
