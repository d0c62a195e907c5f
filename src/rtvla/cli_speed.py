"""The speed-model commands of the CLI: ``rtvla train-speed`` and ``rtvla evaluate``."""

from __future__ import annotations

import shlex
import sys

from rtvla.cli_lists import csv_list, seed_list


def _list(text: str, what: str, cast=str) -> list:
    from rtvla.analysis.rollout import RolloutError

    out = []
    for item in csv_list(text, what):
        try:
            out.append(cast(item))
        except ValueError:
            raise RolloutError(f"{what}: {item!r} is not {'an integer' if cast is int else 'a number'}") from None
    return out


def _train_speed(args) -> int:
    import dataclasses

    from rtvla.analysis import speed_eval
    from rtvla.analysis.rollout import RolloutError, resolve_task
    from rtvla.analysis.speed_dataset import FEATURE_COLUMNS
    from rtvla.models.speed import failure_rate, regression
    from rtvla.models.speed.model_file import SpeedModelError

    command = "rtvla " + " ".join(shlex.quote(a) for a in sys.argv[1:])  # stored in the model file
    task = resolve_task(args.task)[0]
    table = speed_eval.task_chunks(args.data, task)
    hidden = tuple(_list(args.hidden, "--hidden", int))
    training = {"command": command, "task": task, "data": [str(d) for d in args.data]}
    try:
        if args.kind == "regression":
            if args.target not in table.columns:
                raise RolloutError(f"--target {args.target!r} is not a column of the chunk table")
            cfg = regression.RegressionConfig(hidden=hidden, epochs=args.epochs or 400, seed=args.seed,
                                              ignore=tuple(_list(args.ignore, "--ignore")) if args.ignore else ())
            model = regression.train(table[list(FEATURE_COLUMNS)].to_numpy(), table[args.target].to_numpy(), cfg,
                                     progress=not args.quiet)
            training["seeds"] = sorted(int(s) for s in table["seed"].unique())
        else:
            cfg = failure_rate.FailureRateConfig(
                hidden=hidden, epochs=args.epochs or 600, seed=args.seed, window=args.window,
                candidates=tuple(_list(args.candidates, "--candidates", float)), threshold=args.threshold,
                weight_decay=args.weight_decay, ignore=tuple(_list(args.ignore, "--ignore")) if args.ignore else ())
            model, report, info = speed_eval.train_failure_rate(table, cfg, args.holdout, progress=not args.quiet)
            training.update(info)
            if len(report):
                print("overfitting check (a model fit on the train seeds only):")
                print(report.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
                training["check"] = report.to_dict(orient="list")
        path = model.save(args.out, training)
        print(f"trained a {model.kind} model on {len(table)} chunks of {task}: config "
              f"{dataclasses.asdict(cfg)}")
        print(f"  wrote {path}")
        if args.kind == "failure_rate" and args.thresholds:
            seeds = seed_list(args.threshold_seeds, "--threshold-seeds")
            overlap = sorted(set(seeds) & set(training["seeds"]))
            if overlap:
                raise RolloutError(f"--threshold-seeds overlap the training seeds: {overlap[:5]}")
            thresholds = _list(args.thresholds, "--thresholds", float)
            best, t = speed_eval.choose_threshold(task, path, thresholds, seeds, args.runs,
                                                  plant=args.plant, jobs=args.jobs, progress=not args.quiet)
            print(f"threshold choice on seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}):")
            print(t.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
            training["threshold_choice"] = {"seeds": seeds, "table": t.to_dict(orient="list"), "chosen": best}
            path = model.with_threshold(best).save(args.out, training)
            print(f"  chose threshold {best:g}; wrote {path}")
    except SpeedModelError as e:
        print(f"rtvla train-speed: error: {e}", file=sys.stderr)
        return 2
    return 0


def _evaluate(args) -> int:
    from pathlib import Path

    import pandas as pd

    from rtvla.analysis import speed_eval
    from rtvla.analysis.rollout import task_scenarios
    from rtvla.models.speed.model_file import SpeedModelError

    tasks = sorted(task_scenarios()) if args.task == "all" else _list(args.task, "--task")
    conditions = [speed_eval.parse_condition(c) for c in _list(args.conditions, "--conditions")]
    seeds = seed_list(args.seeds)
    try:
        tables = [speed_eval.evaluate(t, conditions, seeds, args.out, plant=args.plant, jobs=args.jobs,
                                      reset_time=args.reset_time, progress=not args.quiet) for t in tasks]
    except SpeedModelError as e:
        print(f"rtvla evaluate: error: {e}", file=sys.stderr)
        return 2
    table = pd.concat(tables, ignore_index=True)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    out = Path(args.table) if args.table else Path(args.out) / "table.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False, float_format="%.4g")
    print(f"  wrote {out}")
    return 0


def add_parsers(sub) -> None:
    tr = sub.add_parser(
        "train-speed", help="train a speed model (failure-rate or regression) from collected chunks",
        description="Train a speed model for one task from the chunk tables of collection sweeps "
                    "(`rtvla sweep ... --chunks`). --kind failure_rate: P(failure | features, factor) from the "
                    "monitor's outcomes (a chunk is failed if its episode failed within --window s of "
                    "demonstration after it), with an overfitting check on held-out collection seeds, and, with "
                    "--thresholds, the threshold of highest throughput on --threshold-seeds (rollouts, chain on). "
                    "--kind regression: the log speed factor of --target.")
    tr.add_argument("--kind", choices=("failure_rate", "regression"), default="failure_rate")
    tr.add_argument("--task", required=True, help="the task (or its scenario)")
    tr.add_argument("--data", action="append", required=True, metavar="DIR", help="a collection sweep (repeatable)")
    tr.add_argument("--out", required=True, metavar="FILE", help="the model file to write (.pt)")
    tr.add_argument("--window", type=float, default=1.5, help="failure label window (s of demonstration; 1.5)")
    tr.add_argument("--epochs", type=int, default=None, help="training epochs (600 failure_rate, 400 regression)")
    tr.add_argument("--seed", type=int, default=0, help="training seed (initial weights; 0)")
    tr.add_argument("--hidden", default="32,32", help="hidden layer widths (32,32)")
    tr.add_argument("--weight-decay", type=float, default=1e-3, help="failure_rate: Adam weight decay (1e-3)")
    tr.add_argument("--candidates", default="1,1.5,2,2.5,3,3.5,4", help="failure_rate: candidate factors")
    tr.add_argument("--threshold", type=float, default=0.1, help="failure_rate: threshold without --thresholds")
    tr.add_argument("--holdout", type=float, default=0.25, help="failure_rate: seeds held out by the check (0.25)")
    tr.add_argument("--ignore", default=None, metavar="NAMES",
                    help="features the model must not use, e.g. s_start (see rtvla.models.speed.features)")
    tr.add_argument("--target", default="factor", help="regression: the chunk column to learn (factor)")
    tr.add_argument("--thresholds", default=None, metavar="LIST", help="failure_rate: thresholds to try")
    tr.add_argument("--threshold-seeds", default="20000-20009", metavar="LIST",
                    help="seeds for the threshold choice, disjoint from training (20000-20009)")
    tr.add_argument("--runs", default="runs/threshold", metavar="DIR", help="the threshold rollouts' folder")
    tr.add_argument("--plant", default="lag", choices=("arm", "lag"))
    tr.add_argument("--jobs", type=int, default=1)
    tr.add_argument("--quiet", action="store_true", help="no progress bars")
    tr.set_defaults(func=_train_speed)

    ev = sub.add_parser(
        "evaluate", help="the speed table: success, cycle time, speed-up, human ratio, throughput per condition",
        description="Run each condition (uniform:F, schedule:TRANSIT/OTHER, learned, learned:MODEL.pt) on the "
                    "seeds with the whole chain on (retimer accel_sqp, MPC, delay compensation), as resumable "
                    "sweeps under --out, and print/write the table (rtvla.analysis.speed_eval).")
    ev.add_argument("--task", required=True, help="comma-separated tasks (or scenarios), or all")
    ev.add_argument("--conditions", required=True, metavar="LIST", help="e.g. uniform:1,uniform:2,schedule:4/2,learned")
    ev.add_argument("--seeds", default="0-99", metavar="LIST", help="seeds, e.g. 0-99 (the held-out evaluation seeds)")
    ev.add_argument("--plant", default="lag", choices=("arm", "lag"))
    ev.add_argument("--reset-time", type=float, default=10.0, help="s per episode to reset the scene (10)")
    ev.add_argument("--jobs", type=int, default=1)
    ev.add_argument("--out", required=True, metavar="DIR", help="the runs' folder; rerun to resume")
    ev.add_argument("--table", default=None, metavar="FILE", help="the table's CSV (default OUT/table.csv)")
    ev.add_argument("--quiet", action="store_true", help="no progress bars")
    ev.set_defaults(func=_evaluate)
