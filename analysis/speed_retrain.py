"""Retrain a throttle collection's day model on its last days only.

``python3 -m rtvla.analysis.speed_retrain FOLDER --day D --train-days K --out MODEL.pt``
trains the regression of day ``D`` of the collection in ``FOLDER`` (``rtvla
collect``) on the labels of days ``D-K+1..D`` (``Collection.train_day``: the
collection's own labels, epochs and seed; ``K`` 0: every day, as the
collection itself does unless made with ``--train-days``). The first days
hold the operator's ramp-up from the slow day-0 base, which the throttle's
bound kept slow whatever they wanted; averaged in, they keep a model slower
than the operator has since learnt to go (docs/results/speed_learning.md).
Prints the path and the training rows, then one JSON line ``{"model": path,
"days": [...], "rows": n}``.
"""

from __future__ import annotations

import argparse
import json
import sys

from rtvla.analysis.collect import Collection
from rtvla.models.speed.load import load_speed_model


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="an rtvla collect --out folder")
    ap.add_argument("--day", type=int, required=True, help="the day whose model to retrain")
    ap.add_argument("--train-days", type=int, required=True, help="train on this many last days (0: all)")
    ap.add_argument("--out", required=True, help="the model file to write")
    args = ap.parse_args(argv)
    collection = Collection.read(args.folder)
    if not (0 <= args.day < collection.cfg.days) or not (collection.day_dir(args.day) / "labels.parquet").is_file():
        raise SystemExit(f"speed_retrain: day {args.day} of {args.folder} is not finished")
    if args.train_days < 0:
        raise SystemExit(f"speed_retrain: --train-days must be >= 0, got {args.train_days}")
    path = collection.train_day(args.day, args.train_days, args.out)
    training = load_speed_model(path).training
    print(f"wrote {path}: days {training['days']}, {training['rows']} rows")
    print(json.dumps({"model": str(path), "days": training["days"], "rows": training["rows"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
