"""``rtvla collect``: throttle data collection in days (``rtvla.analysis.collect``)."""

from __future__ import annotations

import sys

from rtvla.cli_paths import output_folder


def _collect(args) -> int:
    from rtvla.analysis.collect import CollectConfig, Collection

    cfg = CollectConfig(task=args.task, days=args.days, episodes=args.episodes, plant=args.plant,
                        base_speed=args.base_speed, cap=args.cap, bound=args.bound,
                        window_before=args.window_before, window_after=args.window_after, epochs=args.epochs,
                        train_seed=args.train_seed, overrides=args.set or "",
                        label_window=args.label_window, train_days=args.train_days)
    output_folder(args.out)
    try:
        curve = Collection(cfg, args.out, progress=not args.quiet,
                           max_tasks_per_child=args.max_tasks_per_child).run()
    except KeyboardInterrupt:
        print(f"rtvla collect: interrupted; the finished episodes are in {args.out}: rerun the same command to "
              f"resume", file=sys.stderr)
        return 130
    print(f"{cfg.task}: {len(curve)} of {cfg.days} days, {cfg.episodes} episodes a day")
    if len(curve):
        print(curve.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"  wrote {args.out}/days.csv, day<d>/labels.parquet, day<d>/episodes.parquet, models/day<d>.pt")
    return 0


def add_parsers(sub) -> None:
    from rtvla.analysis.rollout import PLANTS

    c = sub.add_parser(
        "collect", help="throttle data collection in days: collect, drop labels near failures, train, deploy",
        description="Days of episodes driven by the simulated throttle operator (interventions instead of "
                    "stops, full chain on), each day's labels near failures dropped, a regression speed model "
                    "trained on every day so far and deployed as the next day's base. Resumable: rerun the same "
                    "command (or with more --days). Seeds 10000 + 1000 day + episode (never 0..99, the "
                    "held-out evaluation seeds). Layout and columns: rtvla.analysis.collect.")
    c.add_argument("--task", required=True, help="a task or its scenario (latch, fixture, shirt)")
    c.add_argument("--days", type=int, required=True, help="days to collect")
    c.add_argument("--episodes", type=int, required=True, help="episodes a day")
    c.add_argument("--plant", default="lag", choices=PLANTS, help="default lag")
    c.add_argument("--base-speed", type=float, default=1.0, help="day 0's uniform base (default 1)")
    c.add_argument("--cap", type=float, default=4.0, help="speed.cap, the absolute cap (default 4)")
    c.add_argument("--bound", type=float, default=1.5,
                   help="throttle.bound: the throttle's range relative to the model (default 1.5)")
    c.add_argument("--window-before", type=float, default=1.5, help="labels dropped before a failure (s, 1.5)")
    c.add_argument("--window-after", type=float, default=0.5, help="labels dropped after a failure (s, 0.5)")
    c.add_argument("--label-window", type=float, default=0.15, metavar="S",
                   help="a chunk's label is the slowest factor of the chunks requested within S s after it "
                        "(its own execution; default 0.15; 0: its own factor)")
    c.add_argument("--train-days", type=int, default=0, metavar="K",
                   help="train each day's model on the last K days' labels (default 0: every day so far)")
    c.add_argument("--epochs", type=int, default=400, help="regression training epochs (default 400)")
    c.add_argument("--train-seed", type=int, default=0, help="regression seed (default 0)")
    c.add_argument("--set", metavar="YAML", default=None, help="overrides for every episode")
    c.add_argument("--max-tasks-per-child", type=int, default=4, metavar="K",
                   help="the worker is replaced after K episodes (default 4)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.add_argument("--out", required=True, metavar="DIR", help="the collection's folder; rerun with it to resume")
    c.set_defaults(func=_collect)
