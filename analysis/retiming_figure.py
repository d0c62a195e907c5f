"""The paper's post-processing figure: velocity, acceleration and jerk of one
run, before (uniform squeeze) and after temporal optimisation.

``before_after_figure(path)`` runs the closed loop once per method on the
same scenario and seed (default: the LagPlant, ramps demonstration, 2x
speed-up, 6 s, so every chunk holds corners where the squeeze turns a
velocity step into an acceleration spike) and plots, for one joint (default:
the one with the largest peak acceleration under the uniform squeeze):

- left: the command the executor sends (``executor.reference``, the retimed
  chunks resampled onto the 4 ms servo grid, splices included);
- right: the arm's realised motion (``plant.q``);

with velocity, acceleration and jerk as first, second and third finite
differences over the servo period. Vertical ticks at the top mark the splices
of the last method's run. Written as a PNG with matplotlib's Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rtvla.analysis.plotting import save_figure
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.scenario import apply_overrides, load_scenario

DEFAULT_OVERRIDES = "{plant: {kind: lag}, duration: 6.0, speed: {factor: 2.0}, demo: {kind: ramps}}"


def servo_derivatives(x: np.ndarray, h: float) -> dict[str, np.ndarray]:
    """Velocity, acceleration, jerk of samples ``x`` (K, n) at period ``h``:
    first, second and third differences, each at the centre of its stencil;
    ``t_v``, ``t_a``, ``t_j`` are those centres in units of samples."""
    v = np.diff(x, axis=0) / h
    a = np.diff(v, axis=0) / h
    j = np.diff(a, axis=0) / h
    k = np.arange(x.shape[0], dtype=float)
    return {"v": v, "a": a, "j": j, "t_v": k[:-1] + 0.5, "t_a": k[1:-1], "t_j": k[1:-2] + 0.5}


def run_methods(methods=("uniform", "accel_sqp"), overrides: str = DEFAULT_OVERRIDES, scenario: str = "default"):
    """One closed-loop episode per method (same scenario and seed): {method: EpisodeResult}."""
    base = load_scenario(scenario, overrides)
    out = {}
    for m in methods:
        out[m] = run(apply_overrides(base, f"{{retimer: {{method: {m}}}, name: retiming_figure_{m}}}"))
    return out


def before_after_figure(path, methods=("uniform", "accel_sqp"), overrides: str = DEFAULT_OVERRIDES,
                        joint: int | None = None, results: dict | None = None) -> Path:
    """Write the figure to ``path`` (PNG) and return the path. ``results``
    (from ``run_methods``) skips the simulations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = results if results is not None else run_methods(methods, overrides)
    methods = list(results)
    h = next(iter(results.values())).scenario.servo_period
    series = {}
    for m, res in results.items():
        log = res.log
        t = log["time"].to_numpy()
        r = log[[c for c in log.columns if c.startswith("executor.reference[")]].to_numpy()
        q = log[[c for c in log.columns if c.startswith("plant.q[")]].to_numpy()
        series[m] = (t, servo_derivatives(r, h), servo_derivatives(q, h))
    if joint is None:
        joint = int(np.argmax(np.max(np.abs(series[methods[0]][1]["a"]), axis=0)))
    colours = {"uniform": "tab:red", "paper_qp": "tab:orange", "accel_sqp": "tab:blue", "toppra": "tab:green"}
    labels = {"uniform": "before: uniform squeeze", "paper_qp": "paper's QP", "accel_sqp": "after: accel_sqp",
              "toppra": "toppra"}
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    rows = (("v", "velocity (rad/s)"), ("a", "acceleration (rad/s²)"), ("j", "jerk (rad/s³)"))
    for col, (title, which) in enumerate((("command sent to the servo (executor reference)", 1),
                                          ("realised arm motion (plant q)", 2))):
        for row, (key, ylabel) in enumerate(rows):
            ax = axes[row, col]
            for m in methods:
                t, *d = series[m]
                dd = d[which - 1]
                tt = t[0] + dd["t_" + key] * h
                peak = np.max(np.abs(dd[key][:, joint]))
                ax.plot(tt, dd[key][:, joint], lw=0.8 if m == "uniform" else 1.0, color=colours.get(m),
                        alpha=0.8, label=f"{labels.get(m, m)} (peak {peak:.3g})")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
            if col == 0:
                ax.set_ylabel(ylabel)
        axes[0, col].set_title(title, fontsize=10)
        axes[-1, col].set_xlabel("time (s)")
    last = results[methods[-1]].chunks
    if len(last):
        splices = last.drop_duplicates("chunk_id")["t_splice"].dropna().to_numpy()
        for ax in axes[0]:
            ax.plot(splices, np.full(splices.size, 1.0), "|", color="k", ms=6,
                    transform=ax.get_xaxis_transform(), clip_on=False)
    s = next(iter(results.values())).scenario
    fig.suptitle(f"Joint {joint + 1}, one run before vs after temporal optimisation "
                 f"({s.plant.kind} plant, {s.demo.kind} demo, {s.speed.factor:g}x, seed {s.seed}; "
                 f"| = splices)", fontsize=11)
    return save_figure(fig, path)


if __name__ == "__main__":
    import sys

    print(before_after_figure(sys.argv[1] if len(sys.argv) > 1 else "retiming_figure.png"))
