"""Figures of the upper-bound analysis (PNG, matplotlib's Agg backend).

- ``timeline_figure(seg, phases, path)``: top, the run's speed-up (the plan's
  demonstration seconds per second) against the largest the control allows,
  on a background tinted by class (motion-bound, control-bound, slack);
  bottom, the largest joint velocity, acceleration and jerk as shares of their
  limits, with the 90 % line. Phase boundaries are drawn and labelled.
- ``profile_figure(seg, scenario, path)``: each joint's velocity, acceleration
  and jerk (rad/s, rad/s^2, rad/s^3) with its limits.
- ``postprocessing_figure(log, scenario, path)``: the paper's "velocity,
  acceleration and jerk after and before post-processing": left, the
  policy's output (the executed path as a function of demonstration time)
  squeezed uniformly into the run's total time; right, the post-processed
  run (retimer and command stage) as the arm realised it; one curve per joint.
"""

from __future__ import annotations

import numpy as np

from rtvla.analysis.bound.motion import motion_limits, profiles
from rtvla.analysis.plotting import save_figure

COLORS = {"motion": "#d62728", "control": "#1f77b4", "slack": "#cccccc"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _class_spans(t, cls):
    """(start, end, class) runs of equal class."""
    change = np.flatnonzero(cls[1:] != cls[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(cls)]])
    h = t[1] - t[0] if len(t) > 1 else 0.004
    return [(t[a], t[b - 1] + h, cls[a]) for a, b in zip(starts, ends)]


def timeline_figure(seg, phases, path, title: str = ""):
    plt = _plt()
    t = seg["time"].to_numpy(float)
    cls = seg["cls"].to_numpy()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(13, 6), sharex=True, height_ratios=[2, 1])
    for a, b, c in _class_spans(t, cls):
        ax.axvspan(a, b, color=COLORS[c], alpha=0.35 if c != "slack" else 0.25, lw=0)
    ax.plot(t, seg["speed"], color="k", lw=1, label="speed-up run")
    ax.plot(t, seg["s_control"], color=COLORS["control"], lw=1.2, ls="--", label="control bound s_control")
    top = float(np.nanmax(np.minimum(seg["s_control"], 3 * max(1.0, float(seg["speed"].max()))))) * 1.1
    ax.set_ylim(0, max(top, float(seg["speed"].max()) * 1.2))
    for _, p in phases.iterrows():
        ax.axvline(p["t_start"], color="k", lw=0.3)
        ax2.axvline(p["t_start"], color="k", lw=0.3)
        if len(phases) <= 40:
            ax.text(p["t_start"], ax.get_ylim()[1], f" {p['phase']}", rotation=90, va="top", fontsize=6)
    from matplotlib.patches import Patch

    handles = ax.get_legend_handles_labels()[0] + [Patch(color=COLORS[c], alpha=0.5, label=f"{c}-bound"
                                                         if c != "slack" else "slack") for c in COLORS]
    ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=5)
    ax.set_ylabel("speed-up (demo s / s)")
    ax.set_title(title + ("" if not title else ": ") + "motion-bound, control-bound, slack")
    for col, lab in (("r_v", "velocity"), ("r_a", "acceleration"), ("r_j", "jerk"), ("r_tool", "tool (task)")):
        if col in seg:
            ax2.plot(t, seg[col], lw=0.8, label=lab)
    ax2.axhline(0.9, color="k", ls=":", lw=0.8)
    ax2.set_ylim(0, 1.2)
    ax2.set_ylabel("share of limit")
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="upper right", fontsize=7, ncol=4)
    return save_figure(fig, path)


def _profile_axes(axes, t, prof, limits, label_prefix=""):
    names = (("v", "velocity (rad/s)", limits.velocity), ("a", "acceleration (rad/s^2)", limits.acceleration),
             ("j", "jerk (rad/s^3)", limits.jerk))
    for ax, (k, lab, lim) in zip(axes, names):
        for i in range(prof[k].shape[1]):
            ax.plot(t, prof[k][:, i], lw=0.7, label=f"joint {i + 1}")
        ax.axhline(float(lim.min()), color="k", ls=":", lw=0.7)
        ax.axhline(-float(lim.min()), color="k", ls=":", lw=0.7)
        ax.set_ylabel(lab)


def profile_figure(seg, scenario, path, title: str = ""):
    plt = _plt()
    t = seg["time"].to_numpy(float)
    prof = {k: seg[[c for c in seg.columns if c.startswith(f"{k}[")]].to_numpy(float) for k in ("v", "a", "j")}
    fig, axes = plt.subplots(3, 1, figsize=(13, 7), sharex=True)
    limits = motion_limits(scenario, prof["v"].shape[1])
    _profile_axes(axes, t, prof, limits)
    for ax, k, lim in zip(axes, "vaj", (limits.velocity, limits.acceleration, limits.jerk)):
        m = float(np.nanmax(np.abs(prof[k]))) if prof[k].size else 1.0
        # Show the smallest limit (dotted) unless the motion stays far below it.
        ax.set_ylim(*(np.array([-1.1, 1.1]) * (float(lim.min()) if m > 0.3 * lim.min() else 1.2 * m)))
    axes[0].legend(fontsize=7, ncol=6, loc="upper right")
    lims = ", ".join(f"{name} {lo:g}-{hi:g}" for name, lo, hi in
                     (("v", limits.velocity.min(), limits.velocity.max()),
                      ("a", limits.acceleration.min(), limits.acceleration.max()),
                      ("j", limits.jerk.min(), limits.jerk.max())))
    axes[0].set_title((title + ": " if title else "") + f"joint profiles (limits {lims}; dotted where in view)")
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path)


def uniform_squeeze_of_run(log, h: float, t_total: float | None = None):
    """The run's executed path as a function of demonstration time, squeezed
    uniformly into ``t_total`` (default: the run's duration): ``(t, q)`` on the servo grid."""
    s = log["executor.s"].to_numpy(float)
    cols = sorted([c for c in log.columns if c.startswith("executor.reference[")], key=lambda c: int(c[19:-1]))
    r = log[cols].to_numpy(float)
    keep = np.concatenate([[True], np.diff(s) > 1e-12])  # a path over s: drop repeats and any step back
    keep &= s >= np.maximum.accumulate(s)
    s, r = s[keep], r[keep]
    t_total = float(log["time"].iloc[-1] - log["time"].iloc[0]) if t_total is None else t_total
    t = np.arange(0.0, t_total + h / 2, h)
    sq = s[0] + (s[-1] - s[0]) * t / t_total
    return t, np.column_stack([np.interp(sq, s, r[:, i]) for i in range(r.shape[1])])


def postprocessing_figure(log, scenario, path, t_end: float | None = None, title: str = ""):
    """Before (uniform squeeze into the same time) beside after (the run's ``plant.q``)."""
    plt = _plt()
    h = scenario.servo_period
    if t_end is not None:
        log = log[log["time"] <= t_end + 1e-9]
    t_after = log["time"].to_numpy(float)
    cols = sorted([c for c in log.columns if c.startswith("plant.q[")], key=lambda c: int(c[8:-1]))
    after = profiles(log[cols].to_numpy(float), h)
    t_before, q_before = uniform_squeeze_of_run(log, h)
    before = profiles(q_before, h)
    limits = motion_limits(scenario, len(cols))
    fig, axes = plt.subplots(3, 2, figsize=(15, 8), sharex=True, sharey="row")
    _profile_axes(axes[:, 0], t_before, before, limits)
    _profile_axes(axes[:, 1], t_after, after, limits)
    for r, k in enumerate("vaj"):
        m = max(float(np.max(np.abs(before[k]))), float(np.max(np.abs(after[k]))))
        axes[r, 0].set_ylim(-1.1 * m, 1.1 * m)
    axes[0, 0].set_title("before: the policy's output squeezed uniformly into the same time")
    axes[0, 1].set_title("after: retimer and command stage, the arm's motion")
    axes[0, 1].legend(fontsize=7, ncol=6, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    peaks = {side: {k: float(np.max(np.abs(p[k]))) for k in "vaj"} for side, p in (("before", before),
                                                                                   ("after", after))}
    rms = {side: {k: float(np.sqrt(np.mean(p[k] ** 2))) for k in "vaj"} for side, p in (("before", before),
                                                                                      ("after", after))}
    return save_figure(fig, path), {"peak": peaks, "rms": rms}
