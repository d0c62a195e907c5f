"""Benchmark: the retiming methods on a fixed set of 50 x 6 chunks.

Chunks: ``rtvla/analysis/data/retimer_chunks.npz`` (``--fixture``), written by
``generate_chunks`` (``--regenerate`` rewrites it; seeded, so the same file
every time). Until the task policies exist they are generated: windows of 50
waypoints at ``dt_demo`` = 25 ms of seeded demonstration paths
(``rtvla.models.demo_path``): ``ramps`` (straight moves between dwells:
velocity steps at the corners), ``smooth`` (shape-preserving cubics), and
``abrupt`` (a smooth window in which one joint makes a quick extra move of
0.03-0.08 rad over 2-4 steps: the paper's "short segments where some joint
rotates abruptly"). Speed factors are 1.4-2.5 (reference steps 10-18 ms,
the reference configuration's, docs/design.md), constant over a chunk or a
linear ramp.

For each method (``uniform``, ``paper_qp``, ``accel_sqp`` with
``keep_duration``, ``toppra``), the default limits (``RetimingLimits()``),
plus ``paper_qp@deg``: the paper's QP with ``lambda_acc`` x (180/pi)^2, i.e.
as if the waypoints were in degrees (the paper does not give its units, and
in radians its acceleration term is too small to matter):

- solve time: wall time of one ``method.retime(waypoints, dt_ref)`` call
  (validation and result included), with the method's solvers already set
  up (one untimed call first); ``--repeat`` calls per chunk (toppra: 1, it
  is two orders of magnitude slower than the QPs); median and p99 over all
  calls. One process, one core; on a shared machine p99 moves with other
  load.
- duration: the total the method chooses, relative to the reference
  ``sum(dt_ref)`` (= the uniform squeeze's).
- smoothness at equal total duration: every method's durations are scaled by
  one factor to the uniform squeeze's total (``accel_sqp`` already has it,
  factor 1; ``paper_qp`` and ``toppra`` are scaled: the same profile run
  faster or slower, which leaves the path and the durations' ratios
  alone); then peak and RMS (time-weighted, over joints and waypoints) of the
  finite-difference joint acceleration and jerk on the waypoints' own time
  grid (``rtvla.models.retiming.path_derivatives``: the three-point formula
  on the non-uniform grid, as the executor's linear interpolation runs the
  path at the waypoints). Scaling may take a step out of ``[dt_min,
  dt_max]``; the table counts the chunks where it does (``out of bounds``).
- ratios: per chunk, the method's peak |acc| (|jerk|) over the uniform
  squeeze's on the same chunk; reported as median and worst over the abrupt
  chunks (the goal: <= 0.5).

Prints two tables, then one line of JSON with the headline figures:

- ``<method>`` is ``uniform``, ``paper_qp``, ``paper_qp_deg``, ``accel_sqp``, ``toppra``;
- ``<method>_solve_ms_median`` / ``<method>_solve_ms_p99``: solve time (ms);
- ``<method>_duration_ratio``: mean over chunks of the method's own total
  duration / the reference's (toppra: how short the chunk can be);
- ``<method>_abrupt_peak_acc_ratio`` / ``<method>_abrupt_peak_jerk_ratio``:
  worst (largest) per-chunk ratio to the uniform squeeze over the abrupt
  chunks, at equal duration; ``..._median`` the median;
- ``<method>_iterations_median``: QP iterations (OSQP's for ``paper_qp``,
  Gauss-Newton steps for ``accel_sqp``);
- ``n_chunks``, ``n_abrupt``, ``repeat``;
- ``goal_paper_qp_1ms``: paper_qp median solve <= 1 ms;
  ``goal_accel_sqp_half``: accel_sqp's worst abrupt ratios (acc and jerk) <= 0.5.

Usage: ``python -m rtvla.analysis.bench_retimer [--repeat 20] [--figure PATH]
[--fixture PATH] [--regenerate]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from rtvla.analysis.retiming_figure import before_after_figure
from rtvla.models import arm
from rtvla.models.demo_path import generate_demo_path
from rtvla.models.retiming import RetimingLimits, make_method, path_derivatives

# Shipped as package data, so the bench runs from an installed package too.
FIXTURE = Path(__file__).resolve().parent / "data" / "retimer_chunks.npz"
H, DT_DEMO = 50, 0.025
# (label, method, changes to the default limits)
VARIANTS = (
    ("uniform", "uniform", {}),
    ("paper_qp", "paper_qp", {}),
    # The paper's acceleration term is in rad^2/s^2 and its weights' units are
    # unknown: the same QP with waypoints in degrees (lambda_acc x (180/pi)^2).
    ("paper_qp@deg", "paper_qp", {"lambda_acc": 10.0 * (180.0 / np.pi) ** 2}),
    ("accel_sqp", "accel_sqp", {}),
    ("toppra", "toppra", {}),
)
METHOD_NAMES = tuple(v[0] for v in VARIANTS)
KINDS = ("ramps", "smooth", "abrupt")


def generate_chunks(seed: int = 0, n_ramps: int = 6, n_smooth: int = 6, n_abrupt: int = 12) -> dict:
    """The fixture's chunks, deterministically from ``seed``: a dict of
    ``waypoints`` (K, H, 6), ``speed_factors`` (K, H-1), ``kind`` (K,) str,
    ``abrupt_joint`` / ``abrupt_step`` (K,) int (-1 if none), ``dt_demo``."""
    rng = np.random.default_rng(seed)
    limits = arm.joint_limits()
    kinds = ["ramps"] * n_ramps + ["smooth"] * n_smooth + ["abrupt"] * n_abrupt
    waypoints, factors, joints, steps = [], [], [], []
    for k, kind in enumerate(kinds):
        path = generate_demo_path(seed * 1000 + k, arm.HOME_Q, duration=12.0,
                                  kind="ramps" if kind == "ramps" else "smooth",
                                  lower=limits.lower, upper=limits.upper)
        s0 = rng.uniform(0.0, 10.0)
        w = path(s0 + DT_DEMO * np.arange(H))
        j = step = -1
        if kind == "abrupt":
            j = int(rng.integers(0, 6))
            step = int(rng.integers(12, 36))
            width = int(rng.integers(2, 5))
            amp = rng.uniform(0.03, 0.08) * rng.choice([-1.0, 1.0])
            u = np.clip((np.arange(H) - step) / width, 0.0, 1.0)
            w[:, j] += amp * u * u * (3 - 2 * u)  # smoothstep over `width` steps
        f = rng.uniform(1.4, 2.5)
        if rng.random() < 0.5:
            f = np.full(H - 1, f)
        else:
            f = np.linspace(f, rng.uniform(1.4, 2.5), H - 1)
        waypoints.append(w)
        factors.append(f)
        joints.append(j)
        steps.append(step)
    return {"waypoints": np.array(waypoints), "speed_factors": np.array(factors), "kind": np.array(kinds),
            "abrupt_joint": np.array(joints), "abrupt_step": np.array(steps), "dt_demo": np.float64(DT_DEMO)}


def save_fixture(path: Path = FIXTURE, seed: int = 0) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **generate_chunks(seed))
    return path


def load_fixture(path: Path = FIXTURE) -> dict:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no chunk fixture at {path}; write it with "
                                "`python -m rtvla.analysis.bench_retimer --regenerate`")
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def smoothness(waypoints, step_durations) -> dict:
    """Peak and time-weighted RMS |acceleration| and |jerk| (see the docstring)."""
    D = path_derivatives(waypoints, step_durations)
    a, j = D["a"], D["j"]
    rms_a = float(np.sqrt(np.sum(D["w_a"][:, None] * a * a) / (np.sum(D["w_a"]) * a.shape[1])))
    rms_j = float(np.sqrt(np.sum(D["w_j"][:, None] * j * j) / (np.sum(D["w_j"]) * j.shape[1])))
    return {"peak_acc": float(np.max(np.abs(a))), "rms_acc": rms_a,
            "peak_jerk": float(np.max(np.abs(j))), "rms_jerk": rms_j,
            "peak_vel": float(np.max(np.abs(D["v"])))}


def run(data: dict, repeat: int = 20, variants=VARIANTS) -> dict:
    """Every method on every chunk: per method, arrays over chunks."""
    W, F = data["waypoints"], data["speed_factors"]
    dt_demo = float(data["dt_demo"])
    out = {}
    for label, name, changes in variants:
        limits = dataclasses.replace(RetimingLimits(), **changes)
        method = make_method(name, limits)
        reps = 1 if name == "toppra" else repeat  # toppra: far slower than the QPs
        times, rows = [], []
        for w, f in zip(W, F):
            dt_ref = dt_demo / f
            r = method.retime(w, dt_ref)  # first call sets solvers up (untimed)
            for _ in range(reps):
                t0 = time.perf_counter()
                r = method.retime(w, dt_ref)
                times.append(time.perf_counter() - t0)
            t_ref = float(np.sum(dt_ref))
            scale = t_ref / r.duration
            dt_eq = r.step_durations * scale
            row = smoothness(w, dt_eq)
            row.update(duration_ratio=r.duration / t_ref, iterations=r.iterations, status=r.status,
                       out_of_bounds=bool(np.any(dt_eq < limits.dt_min * (1 - 1e-9))
                                          or np.any(dt_eq > limits.dt_max * (1 + 1e-9))),
                       vel_violation=bool(np.any(np.abs(np.diff(w, axis=0)) / dt_eq[:, None]
                                                 > limits.v_max_for(w.shape[1]) * (1 + 1e-9))))
            rows.append(row)
        out[label] = {"times": np.array(times),
                      **{k: np.array([row[k] for row in rows]) for k in rows[0]}}
    u = out["uniform"]
    for name in out:
        for k in ("peak_acc", "peak_jerk", "rms_acc", "rms_jerk"):
            out[name][k + "_ratio"] = out[name][k] / u[k]
    return out


def summarize(data: dict, res: dict, repeat: int) -> dict:
    abrupt = data["kind"] == "abrupt"
    js = {"n_chunks": int(len(data["kind"])), "n_abrupt": int(abrupt.sum()), "repeat": int(repeat)}
    for label in res:
        r, name = res[label], label.replace("@", "_")
        js[f"{name}_solve_ms_median"] = round(float(np.median(r["times"])) * 1e3, 4)
        js[f"{name}_solve_ms_p99"] = round(float(np.percentile(r["times"], 99)) * 1e3, 4)
        js[f"{name}_duration_ratio"] = round(float(np.mean(r["duration_ratio"])), 4)
        js[f"{name}_iterations_median"] = float(np.median(r["iterations"]))
        for k in ("peak_acc", "peak_jerk"):
            js[f"{name}_abrupt_{k}_ratio"] = round(float(np.max(r[k + "_ratio"][abrupt])), 4)
            js[f"{name}_abrupt_{k}_ratio_median"] = round(float(np.median(r[k + "_ratio"][abrupt])), 4)
    js["goal_paper_qp_1ms"] = bool(js["paper_qp_solve_ms_median"] <= 1.0)
    js["goal_accel_sqp_half"] = bool(js["accel_sqp_abrupt_peak_acc_ratio"] <= 0.5
                                     and js["accel_sqp_abrupt_peak_jerk_ratio"] <= 0.5)
    return js


def print_tables(data: dict, res: dict) -> None:
    kinds = data["kind"]
    print(f"{len(kinds)} chunks of {data['waypoints'].shape[1]} x {data['waypoints'].shape[2]} "
          f"({', '.join(f'{(kinds == k).sum()} {k}' for k in KINDS)}); limits: RetimingLimits()")
    print()
    print(f"{'method':<12} {'median ms':>10} {'p99 ms':>8} {'iters':>6} {'T/T_ref':>8} "
          f"{'v>v_max':>8} {'out of bounds':>14}  status")
    for name in res:
        r = res[name]
        status = ", ".join(f"{s}: {(r['status'] == s).sum()}" for s in np.unique(r["status"]))
        print(f"{name:<12} {np.median(r['times']) * 1e3:>10.3f} {np.percentile(r['times'], 99) * 1e3:>8.3f} "
              f"{np.median(r['iterations']):>6.0f} {np.mean(r['duration_ratio']):>8.3f} "
              f"{int(r['vel_violation'].sum()):>8d} {int(r['out_of_bounds'].sum()):>14d}  {status}")
    print()
    print("At equal total duration (the uniform squeeze's); median over chunks [abrupt: median / worst "
          "ratio to uniform]")
    print(f"{'method':<12} {'kind':<7} {'peak|a|':>8} {'rms a':>7} {'peak|j|':>9} {'rms j':>8} "
          f"{'peak a/uni':>15} {'peak j/uni':>15}")
    for name in res:
        r = res[name]
        for kind in KINDS:
            sel = kinds == kind
            ra, rj = r["peak_acc_ratio"][sel], r["peak_jerk_ratio"][sel]
            print(f"{name:<12} {kind:<7} {np.median(r['peak_acc'][sel]):>8.1f} {np.median(r['rms_acc'][sel]):>7.2f} "
                  f"{np.median(r['peak_jerk'][sel]):>9.0f} {np.median(r['rms_jerk'][sel]):>8.1f} "
                  f"{np.median(ra):>7.3f}/{np.max(ra):<7.3f} {np.median(rj):>7.3f}/{np.max(rj):<7.3f}")
    print("(acceleration rad/s^2, jerk rad/s^3: finite differences on the waypoints' time grid)")


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=20, help="timed calls per chunk (default 20; toppra 1)")
    p.add_argument("--fixture", type=Path, default=FIXTURE, help="chunk fixture (.npz)")
    p.add_argument("--regenerate", action="store_true", help="rewrite the fixture from generate_chunks(0) first")
    p.add_argument("--figure", type=Path, default=None,
                   help="also write the before/after figure (PNG) of one closed-loop run")
    a = p.parse_args(argv)
    if a.regenerate:
        print(f"wrote {save_fixture(a.fixture)}")
    data = load_fixture(a.fixture)
    res = run(data, a.repeat)
    print_tables(data, res)
    if a.figure is not None:
        print(f"figure: {before_after_figure(a.figure)}")
    js = summarize(data, res, a.repeat)
    print(json.dumps(js))
    return js


if __name__ == "__main__":
    main()
