"""The paper's pre-amplification figure: reference, MPC command and realised path.

``plot(mpc_log, baseline_log, path)`` draws one joint through a move: the
executor's reference ``r``, the MPC's command ``y`` -- ahead of the reference
and overshooting it at the corners, the pre-amplification that lets the
lagging servo follow -- the realised path ``q`` with the MPC, and the
realised path of the baseline (command = reference), which trails the
reference by about tau. Below it, the tracking errors ``r - q`` of both.

The logs are ``rtvla.diagrams.logs`` frames of the same scenario (same seed)
with ``command.kind`` ``mpc`` and ``reference``. The joint and window default
to the largest reference speed change of the episode.

``python -m rtvla.analysis.bench_mpc --out mpc_preamplification.png`` draws it
from fresh runs (3x, ArmPlant), beside its timing tables.
"""

from __future__ import annotations

import numpy as np

from rtvla.analysis.plotting import save_figure


def pick_window(log, span: float = 0.9):
    """(joint, t0, t1): the joint and window around the episode's largest
    change of reference velocity."""
    t = log["time"].to_numpy()
    r = log[[c for c in log.columns if c.startswith("executor.reference[")]].to_numpy()
    v = np.gradient(r, t, axis=0)
    dv = np.abs(np.diff(v, axis=0))
    k, j = np.unravel_index(int(np.argmax(dv)), dv.shape)
    t0 = max(t[0], t[k] - 0.35 * span)
    return int(j), float(t0), float(min(t[-1], t0 + span))


def plot(mpc_log, baseline_log, path, joint=None, window=None, title: str = "") -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    j, t0, t1 = pick_window(mpc_log)
    if joint is not None:
        j = joint
    if window is not None:
        t0, t1 = window
    t = mpc_log["time"].to_numpy()
    sel = (t >= t0) & (t <= t1)
    tb = baseline_log["time"].to_numpy()
    selb = (tb >= t0) & (tb <= t1)
    r = mpc_log[f"executor.reference[{j}]"].to_numpy()
    y = mpc_log[f"command.y[{j}]"].to_numpy()
    q = mpc_log[f"plant.q[{j}]"].to_numpy()
    rb = baseline_log[f"executor.reference[{j}]"].to_numpy()
    qb = baseline_log[f"plant.q[{j}]"].to_numpy()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
    ax.plot(t[sel], r[sel], color="black", lw=2.2, label="reference $r$")
    ax.plot(t[sel], y[sel], color="tab:red", lw=1.4, label="MPC command $y$ (pre-amplified)")
    ax.plot(t[sel], q[sel], color="tab:blue", lw=1.8, ls="--", label="realised $q$, MPC")
    ax.plot(tb[selb], qb[selb], color="tab:gray", lw=1.4, ls=":", label="realised $q$, command = reference")
    ax.set_ylabel(f"joint {j + 1} (rad)")
    ax.legend(loc="best", fontsize=9)
    ax.set_title(title or "Spatial optimisation: the command leads the reference so the lagging servo tracks it")
    ax.grid(alpha=0.3)
    ax2.plot(t[sel], 1e3 * (r[sel] - q[sel]), color="tab:blue", label="MPC")
    ax2.plot(tb[selb], 1e3 * (rb[selb] - qb[selb]), color="tab:gray", ls=":", label="command = reference")
    ax2.axhline(0.0, color="black", lw=0.6)
    ax2.set_ylabel("$r - q$ (mrad)")
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="best", fontsize=9)
    ax2.grid(alpha=0.3)
    return str(save_figure(fig, path))
