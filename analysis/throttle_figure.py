"""The paper's throttle figure: one collection episode's joint velocities, with
the intervals the operator sped up and slowed down shaded (section 5.2).

``python3 -m rtvla.analysis.throttle_figure COLLECTION --day D --episode E --out PNG``
replays episode ``E`` of day ``D`` of a ``rtvla collect`` folder exactly (the
same scenario: its seed, the operator's memory before it, the day's base
model; the run is deterministic) and draws each joint's velocity over time;
blue bands where the throttle was above 1 (the person sped the robot up
over the model), red where below (slowed it down), the speed factor the
chunks ran at beneath, and the interventions marked. Prints the shares of
time sped up / slowed down and ends with one JSON line: ``{"sped_up": share,
"slowed": share, "mean_factor": x, "interventions": n, "episode_time": s}``.
"""

from __future__ import annotations

import argparse
import json
import sys
import numpy as np

from rtvla.analysis.collect import Collection, episode_spec
from rtvla.analysis.plotting import save_figure
from rtvla.analysis.rollout import build_scenario
from rtvla.diagrams.closed_loop import run
from rtvla.models.operator import OperatorMemory


def replay(folder, day: int, episode: int):
    """The ``EpisodeResult`` of the stored episode, run again."""
    collection = Collection.read(folder)
    cfg = collection.cfg
    record = json.loads(collection.episode_file(day, episode).read_text())
    model = collection.model_path(day - 1) if day > 0 else None
    spec = episode_spec(cfg, day, episode, OperatorMemory.from_dict(record["memory_before"]), model)
    if spec.key_id() != record["key"]:
        raise SystemExit(f"throttle_figure: episode {episode} of day {day} in {folder} was not made by this rtvla "
                         f"(its key differs)")
    return run(build_scenario(spec)), record


def plot(result, path, title: str) -> tuple:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = result.log
    t = log["time"].to_numpy()
    throttle = log["throttle.value"].to_numpy()
    v = log[[c for c in log.columns if c.startswith("plant.v[")]].to_numpy()
    chunks = result.chunks[(result.chunks["rejected"] == "") & (result.chunks["step"] == 0)]
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(12, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    up, down = throttle > 1.0 + 1e-9, throttle < 1.0 - 1e-9
    for mask, colour, label in ((up, "tab:blue", "operator sped up"), (down, "tab:red", "operator slowed down")):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
        for i, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            for axis in (ax, bx):
                axis.axvspan(t[a], t[min(b, len(t) - 1)], color=colour, alpha=0.15, lw=0,
                             label=label if (axis is ax and i == 0) else None)
    for j in range(v.shape[1]):
        ax.plot(t, v[:, j], lw=0.8, label=f"joint {j + 1}")
    for r in result.summary.get("interventions", []):
        ax.axvline(r["time"], color="black", ls="--", lw=0.8)
        ax.annotate(r["phase"], (r["time"], ax.get_ylim()[1]), fontsize=6, rotation=90, va="top", ha="right")
    ax.set_ylabel("joint velocity (rad/s)")
    ax.legend(fontsize=7, ncol=4, loc="lower left")
    bx.step(chunks["t_splice"], chunks["speed_factor"], where="post", color="black", lw=1)
    bx.set_ylabel("speed factor\n(x demonstration)")
    bx.set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path), float(up.mean()), float(down.mean())


def main(argv=None) -> int:
    a = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    a.add_argument("collection", help="an rtvla collect --out folder")
    a.add_argument("--day", type=int, required=True)
    a.add_argument("--episode", type=int, required=True)
    a.add_argument("--out", required=True, help="the PNG")
    args = a.parse_args(argv)
    result, record = replay(args.collection, args.day, args.episode)
    s = result.summary
    title = (f"{s['task']}, day {args.day} episode {args.episode} (seed {s['seed']}): throttle on the day's model, "
             f"{s['n_interventions']} interventions, episode time {s['episode_time']:.1f} s")
    path, up, down = plot(result, args.out, title)
    factor = float(result.chunks.loc[result.chunks["rejected"] == "", "speed_factor"].mean())
    print(f"{title}\n  sped up {up:.0%} of the time, slowed down {down:.0%}; mean factor {factor:.2f}\n  wrote {path}")
    print(json.dumps({"sped_up": up, "slowed": down, "mean_factor": factor, "interventions": s["n_interventions"],
                      "episode_time": s["episode_time"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
