"""One episode's logs as a rerun recording (``.rrd``), on the simulation's time line.

``rtvla simulate --rrd FILE`` and ``rtvla trace RUN_DIR --rrd FILE`` write it;
open it with ``rerun FILE`` (rerun-sdk, the optional extra ``rtvla[viz]``).
Timeline ``sim_time`` (s of simulated time). Entities (``ENTITIES``):

- ``joint{i}/true``, ``/reported``, ``/commanded``, ``/reference``: per servo
  tick, the arm's true joint ``plant.q``, the delayed reading ``proprio.q``
  as the controller has it then, the command ``command.y`` and the
  executor's reference (rad); ``joint{i}/splice``: the new chunk's value at
  each splice (points).
- ``chunks/joint{i}``: every chunk the executor received, logged when it
  arrived, as one line strip of its retimed waypoints (x: robot time s,
  y: rad); the newest replaces the one before.
- ``splice/jump`` (rad) and ``splice/late`` (s): at each splice.
- ``speed/factor``: the speed factor of each waypoint step in force (from the
  chunk's splice to the next).
- ``inference/busy`` (0/1 per tick) and ``inference/latency`` (s, request to
  answer, at the answer): the inference spans.
- ``camera/index`` and ``camera/content/c{j}``: each frame's content as
  scalars at its arrival (none of the scenarios renders images).
- ``events``: text: each rejected chunk with its reason, a policy timeout,
  the task's outcome.
- ``task/progress``: with a task, the monitor's progress.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

TIMELINE = "sim_time"
PER_TICK = ("true", "reported", "commanded", "reference")
_SOURCE = {"true": "plant.q", "reported": "proprio.q", "commanded": "command.y", "reference": "executor.reference"}


class RerunMissing(ImportError):
    """rerun-sdk is not installed."""


def _rerun():
    try:  # optional dependency (rtvla[viz]): imported only when a recording is written
        import rerun
        import rerun.blueprint
    except ImportError:
        raise RerunMissing('writing a rerun recording needs rerun-sdk: pip install "rtvla[viz]"') from None
    return rerun


def num_joints(log: pd.DataFrame) -> int:
    return sum(1 for c in log.columns if c.startswith("plant.q["))


def _blueprint(rrb, n: int):
    joints = [rrb.TimeSeriesView(origin=f"/joint{i}", name=f"joint {i} (rad)") for i in range(n)]
    rows = [rrb.Horizontal(*joints[k:k + 3]) for k in range(0, n, 3)]
    timing = rrb.Vertical(rrb.TimeSeriesView(origin="/inference", name="inference (busy, latency s)"),
                          rrb.TimeSeriesView(origin="/speed", name="speed factor"),
                          rrb.TimeSeriesView(origin="/splice", name="splice: jump rad, late s"))
    chunks = rrb.Spatial2DView(origin="/chunks", name="newest chunk per joint (t s, q rad)")
    return rrb.Blueprint(rrb.Vertical(*rows, rrb.Horizontal(timing, chunks, rrb.TextLogView(origin="/events"))),
                         collapse_panels=True)


class _Recording:
    """The open stream and the samples logged so far per entity."""

    def __init__(self, rr, rec):
        self.rr, self.rec = rr, rec
        self.counts: dict[str, int] = {}

    def series(self, entity, t, values, points=False):
        rr, rec = self.rr, self.rec
        t, values = np.asarray(t, float), np.asarray(values, float)
        if t.size == 0:
            return
        if points:
            rec.log(entity, rr.SeriesPoints(markers="circle", marker_sizes=1.5), static=True)
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                         columns=rr.Scalars.columns(scalars=values))
        self.counts[entity] = self.counts.get(entity, 0) + t.size

    def text(self, t, message, level="INFO"):
        self.rec.set_time(TIMELINE, duration=float(t))
        self.rec.log("events", self.rr.TextLog(message, level=level))
        self.counts["events"] = self.counts.get("events", 0) + 1


def write_rrd(log: pd.DataFrame, chunks: pd.DataFrame, frames: pd.DataFrame, path, summary: dict | None = None,
              name: str = "rtvla") -> dict[str, int]:
    """Write the recording; return {entity path: samples}."""
    rr = _rerun()
    rec = rr.RecordingStream("rtvla", recording_id=name)
    rec.save(str(path))
    n = num_joints(log)
    rec.send_blueprint(_blueprint(rr.blueprint, n))
    out = _Recording(rr, rec)

    t = log["time"].to_numpy()
    _log_ticks(out, log, t, n)
    heads = chunks.drop_duplicates("chunk_id") if len(chunks) else chunks
    got = chunks[chunks["step"] >= 0] if len(chunks) else chunks
    spliced = heads[heads["rejected"] == ""] if len(heads) else heads
    if len(got):
        _log_chunks(out, got, n)
    if len(spliced):
        _log_splices(out, spliced, got, n)
    if len(heads):
        for row in heads[heads["rejected"] != ""].itertuples(index=False):
            out.text(row.t_received, f"chunk {row.chunk_id} rejected: {row.rejected}", "WARN")
    if len(frames):
        _log_frames(out, frames)
    _log_outcome(out, log, t, summary)
    rec.flush()
    rec.disconnect()
    return out.counts


def _log_ticks(out: _Recording, log: pd.DataFrame, t: np.ndarray, n: int) -> None:
    """The per-tick series: each joint's ``PER_TICK`` values, inference busy, task progress."""
    for i in range(n):
        for kind in PER_TICK:
            out.series(f"joint{i}/{kind}", t, log[f"{_SOURCE[kind]}[{i}]"])
    out.series("inference/busy", t, log["policy.busy"])
    if "monitor.progress" in log:
        out.series("task/progress", t, log["monitor.progress"])


def _log_chunks(out: _Recording, got: pd.DataFrame, n: int) -> None:
    """Each answer's latency, and each received chunk as a line strip per joint at its arrival."""
    rr, rec = out.rr, out.rec
    answered = got.drop_duplicates("chunk_id")
    out.series("inference/latency", answered["t_answer"], answered["t_answer"] - answered["t_request"], points=True)
    qcols = [f"q[{i}]" for i in range(n)]
    for cid, rows in got.groupby("chunk_id", sort=True):
        rec.set_time(TIMELINE, duration=float(rows["t_received"].iloc[0]))
        for i in range(n):
            rec.log(f"chunks/joint{i}", rr.LineStrips2D([np.c_[rows["t"], rows[qcols[i]]]]))
            out.counts[f"chunks/joint{i}"] = out.counts.get(f"chunks/joint{i}", 0) + 1


def _log_splices(out: _Recording, spliced: pd.DataFrame, got: pd.DataFrame, n: int) -> None:
    """At each splice its jump, lateness and the new chunk's joint values; the
    speed factor of each step in force from that splice to the next."""
    ts = spliced["t_splice"].to_numpy()
    out.series("splice/jump", ts, spliced["jump"], points=True)
    out.series("splice/late", ts, spliced["late"], points=True)
    ends = np.append(ts[1:], np.inf)
    sf_t, sf_v = [], []
    joint_at = {i: [] for i in range(n)}
    for (cid, t0), t1 in zip(spliced[["chunk_id", "t_splice"]].itertuples(index=False), ends):
        rows = got[got["chunk_id"] == cid]
        tt = rows["t"].to_numpy()
        for i in range(n):
            joint_at[i].append(np.interp(t0, tt, rows[f"q[{i}]"].to_numpy()))
        keep = (tt >= t0 - 1e-12) & (tt < t1) & np.isfinite(rows["speed_factor"].to_numpy())
        sf_t.append(tt[keep])
        sf_v.append(rows["speed_factor"].to_numpy()[keep])
    out.series("speed/factor", np.concatenate(sf_t), np.concatenate(sf_v))
    for i in range(n):
        out.series(f"joint{i}/splice", ts, joint_at[i], points=True)


def _log_frames(out: _Recording, frames: pd.DataFrame) -> None:
    """Each camera frame's index and content scalars at its arrival."""
    ta = frames["t_available"].to_numpy()
    out.series("camera/index", ta, frames["index"])
    for c in [c for c in frames.columns if c.startswith("content[")]:
        out.series(f"camera/content/c{c[8:-1]}", ta, frames[c])


def _log_outcome(out: _Recording, log: pd.DataFrame, t: np.ndarray, summary: dict | None) -> None:
    """The events closing the episode: the first policy timeout, the task's outcome."""
    timed_out = log.index[log["executor.policy_timeout"] > 0.5]
    if len(timed_out):
        out.text(log.loc[timed_out[0], "time"],
                 "policy timeout: a request went unanswered past the executor's deadline", "ERROR")
    if summary and summary.get("outcome") in ("success", "failure"):
        at = summary.get("failure_time") if summary["outcome"] == "failure" else summary.get("cycle_time")
        at = float(at) if at is not None and np.isfinite(at) else float(t[-1])
        out.text(at, f"task {summary.get('task')}: {summary['outcome']}"
                     + (f" in phase {summary.get('failure_phase')} ({summary.get('failure_cause')})"
                        if summary["outcome"] == "failure" else ""), "INFO" if summary["outcome"] == "success" else "WARN")


def trace_run_dir(run_dir, path) -> dict[str, int]:
    """``write_rrd`` from the files ``rtvla simulate --out RUN_DIR`` wrote."""
    d = Path(run_dir)
    missing = [f for f in ("log.parquet", "chunks.parquet", "frames.parquet") if not (d / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{str(run_dir)!r} is not a run folder of `rtvla simulate --out`: no {', '.join(missing)}")
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").is_file() else None
    return write_rrd(pd.read_parquet(d / "log.parquet"), pd.read_parquet(d / "chunks.parquet"),
                     pd.read_parquet(d / "frames.parquet"), path, summary=summary, name=d.name)


def read_counts(path) -> dict[str, int]:
    """{entity path: samples} of a recording, read back with rerun's own reader."""
    _rerun()
    from rerun.chunk import RrdReader  # optional dependency, as above

    counts: dict[str, int] = {}
    for chunk in RrdReader(str(path)).store().stream():
        if chunk.is_static:
            continue
        e = chunk.entity_path.lstrip("/")
        counts[e] = counts.get(e, 0) + chunk.num_rows
    return counts
