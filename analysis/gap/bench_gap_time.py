"""Wall time of one ``rtvla gap`` run on a 25 s, 200 Hz, 6-joint log, side by side.

Writes a synthetic log (``synthetic.make_log``: 25 s, readings every 5 ms
with jitter, 6 joints, camera frames, a hidden lag 0.20 s and a 15 ms dead
time: the two-effect case the joint search exists for), then runs
``rtvla gap LOG --scenario lag`` with each given command -- by default this
checkout's (``python -m rtvla.cli`` of the running interpreter) and the
reference checkout's through the system ``python3`` -- alternately, ``--repeats``
times each, so that both see the same load on a shared machine. Prints a
table (per run: seconds, what was found) and ends with one JSON line:
``{"seconds": {label: [..]}, "median": {label: s}, "found": {label: [..]}, ...}``.

Usage: ``python -m rtvla.analysis.gap.bench_gap_time [--repeats 1] [--reference python3] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HIDDEN = (("lag_tau", {"tau": 0.20}), ("dead_time", {"d": 0.015}))


def write_log(path: Path, seed: int = 3) -> None:
    from rtvla.analysis.gap.data import write_arm_log
    from rtvla.analysis.gap.synthetic import make_log

    s = make_log(HIDDEN, seed=seed, duration=25.0, sample=0.005, num_joints=6)
    write_arm_log(path, s.log)


def run_once(python: str, log: Path, out: Path) -> tuple[float, str]:
    t = time.perf_counter()
    p = subprocess.run([python, "-m", "rtvla.cli", "gap", str(log), "--scenario", "lag", "--out", str(out)],
                       capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if p.returncode != 0:
        raise RuntimeError(f"{python} rtvla gap failed ({p.returncode}): {p.stderr[-2000:]}")
    found = next((line for line in p.stdout.splitlines() if line.startswith("found:")), "")
    return seconds, found.split(";")[0].removeprefix("found: ")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--reference", default="python3", help="the interpreter whose rtvla is the reference")
    p.add_argument("--out", default=None, help="keep the log and the reports here (default: a temporary folder)")
    a = p.parse_args(argv)
    commands = {"this": sys.executable, "reference": a.reference}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(a.out or tmp)
        base.mkdir(parents=True, exist_ok=True)
        log = base / "log_25s_200hz_6j.csv"
        write_log(log)
        for label, py in commands.items():  # compile the numba kernels of each checkout once, untimed
            run_once(py, log, base / f"warm_{label}")
        seconds = {k: [] for k in commands}
        found = {k: [] for k in commands}
        print(f"{'run':>3} {'checkout':<10} {'seconds':>8}  found")
        for i in range(a.repeats):
            for label, py in commands.items():
                s, f = run_once(py, log, base / f"{label}_{i}")
                seconds[label].append(s)
                found[label].append(f)
                print(f"{i:>3} {label:<10} {s:8.1f}  {f}", flush=True)
    out = dict(log="25 s, 200 Hz, 6 joints, camera 30 fps, hidden lag_tau 0.20 s + dead_time 15 ms",
               seconds=seconds, median={k: statistics.median(v) for k, v in seconds.items()}, found=found,
               commands={k: f"{py} -m rtvla.cli gap LOG --scenario lag --out DIR" for k, py in commands.items()})
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
