"""Replay, characterise, fit sets of candidate effects, rank them, choose one.

Split: the log is cut into blocks of 0.8 s; of every five consecutive blocks,
two spread out (the 2nd and 4th; ``train_fraction`` 0.6) are held out, the
rest is the training part. Interleaved rather than "the last 40 %", because a
log's excitation is uneven: a saturation or a breakaway that happens to occur
only early in the log would otherwise be invisible in the held-out part, and
no model could show a held-out reduction. The replay runs over the whole log
(the commands are inputs), residuals are scored on each part separately.

Fitting: a candidate effect's parameters (per joint; in a joint fit
together with those of the other effects of its set, refitted from their
values, since a first effect fitted alone absorbs part of a second one) are
fitted on the training part with ``scipy.optimize.least_squares`` (bounded,
in parameters scaled to [0, 1], forward differences one replay per
parameter since the joints do not interact). Effects that are not smooth
(quantisation) are estimated directly and left out while others fit.

Ranking: by the held-out residual RMS ratio (after / before the candidate)
times ``1 + penalty_per_param * k`` for an effect of k parameters per joint
(default 0.02: a second parameter must cut what remains by 2 % more), i.e.
an AIC-like trade scored on data the fit did not see. Relative rather than
added to the ratio, because once an effect explains most of the gap the
ratios of the close alternatives (Coulomb friction and stiction) are small,
and an added constant would then outweigh a real difference between them.

Search (``search``): a beam over sets of effects, up to ``max_effects``;
a set is accepted only if each of its effects cuts the held-out RMS of the
rest by at least ``min_improvement`` (default 10 %); the lowest score among
those wins, else "no effect needed".
"""

from __future__ import annotations

import math
import numbers
import time as _time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

from rtvla.analysis.gap.model import (EFFECTS, ServoModel, command_grid, link_grid, predict_camera, predict_readings,
                                      simulate_grid)
from rtvla.analysis.gap.words import bound_flags
from rtvla.models import arm as arm_model
from rtvla.models.arguments import whole_number
from rtvla.models.servo.lag import DEFAULT_TAU


@dataclass
class GapData:
    """A log prepared for replay: the held target grid and the readings."""

    t0: float
    y_grid: np.ndarray  # (K, n)
    q0: np.ndarray
    t_reported: list
    reported: list
    t_split: float
    gravity: Optional[np.ndarray] = None  # (K+1, n) gravity generalized forces on the nominal grid, N m
    t_camera: Optional[list] = None  # per joint: camera frame stamps
    camera: Optional[list] = None  # per joint: positions measured in the frames
    camera_delay: float = 0.0  # the scenario's t_camera (s)
    block: float = 0.0  # > 0: interleaved split in blocks of this length (s); 0: held out = t >= t_split
    origin: float = 0.0  # the first block's start (s)
    test_slots: tuple = (1, 3)  # held-out blocks of every cycle of 5

    def is_test(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.block <= 0:
            return t >= self.t_split
        slot = np.floor((t - self.origin) / self.block).astype(int) % SPLIT_CYCLE
        return np.isin(slot, self.test_slots)

    @property
    def num_joints(self) -> int:
        return len(self.reported)

    @property
    def has_camera(self) -> bool:
        return self.camera is not None

    @property
    def channel_stamps(self) -> list:
        """The residual channels: each joint's readings, then (with frames) each joint's camera positions."""
        return list(self.t_reported) + (list(self.t_camera) if self.has_camera else [])

    @property
    def measured(self) -> list:
        return list(self.reported) + (list(self.camera) if self.has_camera else [])

    def mask(self, part: str) -> list:
        if part == "train":
            return [~self.is_test(t) for t in self.channel_stamps]
        if part == "test":
            return [self.is_test(t) for t in self.channel_stamps]
        return [np.ones(t.size, dtype=bool) for t in self.channel_stamps]


SPLIT_CYCLE = 5


def prepare(log, period: float, t_proprio: float, train_fraction: float = 0.6, gravity_fn=None,
            tau: float = DEFAULT_TAU, t_camera: float = 0.055, block: float = 0.8) -> GapData:
    """A ``GapData`` from an ``ArmLog``: the servo grid starts at the first
    command, the arm rests at its first reading before that. ``t_camera``:
    the scenario's exposure-to-stamp delay, for the log's camera frames.

    The split (module docstring): blocks of ``block`` seconds, of every 5
    consecutive blocks ``round(5 (1 - train_fraction))`` spread out are held
    out (``block = 0``: the last ``1 - train_fraction`` of the log)."""
    t0 = min(float(t[0]) for t in log.t_commanded)
    t_end = max(float(t[-1]) for t in log.t_reported)
    K = int(math.ceil((t_end - t0) / period)) + 1
    y = np.column_stack([command_grid(tc, c, t0, period, K) for tc, c in zip(log.t_commanded, log.commanded)])
    q0 = np.array([r[0] for r in log.reported])
    t_start = min(float(t[0]) for t in log.t_reported)
    data = GapData(t0, y, q0, [np.asarray(t) for t in log.t_reported], [np.asarray(r) for r in log.reported],
                   t_start + train_fraction * (t_end - t_start))
    if block > 0:
        k = int(min(SPLIT_CYCLE - 1, max(1, round(SPLIT_CYCLE * (1 - train_fraction)))))
        data.block, data.origin = float(block), t_start
        data.test_slots = {1: (2,), 2: (1, 3), 3: (1, 2, 4), 4: (1, 2, 3, 4)}[k]
    _check_split(data, t_end - t_start)
    if getattr(log, "camera", None) is not None:
        data.t_camera = [np.asarray(t) for t in log.t_camera]
        data.camera = [np.asarray(c) for c in log.camera]
        data.camera_delay = float(t_camera)
    if gravity_fn is not None:
        grid = simulate_grid(ServoModel(tau, period, t_proprio), y, q0)
        data.gravity = gravity_fn(grid)
    return data


MIN_SPLIT_READINGS = 10  # per joint, in the training part and in the held-out part each


def _check_split(data: GapData, span: float) -> None:
    """A log too short for the split would give no held-out residual (NaN
    figures and "no effect needed", which says nothing): a clear error instead."""
    for j, t in enumerate(data.t_reported):
        test = int(np.count_nonzero(data.is_test(t)))
        train = t.size - test
        if min(train, test) < MIN_SPLIT_READINGS:
            split = (f"blocks of {data.block:g} s, {len(data.test_slots)} of every {SPLIT_CYCLE} held out"
                     if data.block > 0 else f"the part after t = {data.t_split:g} s held out")
            raise ValueError(
                f"gap log: joint {j} has {train} readings to fit on and {test} held out ({split}); "
                f"at least {MIN_SPLIT_READINGS} of each are needed. The log spans {span:.3g} s: record a "
                f"longer one (the README says what a log should exercise)")


def arm_gravity(grid: np.ndarray) -> np.ndarray:
    """Gravity generalized forces (N m) of the arm model along ``grid`` (K+1, 6)."""
    from pydrake.multibody.plant import MultibodyPlant


    plant = MultibodyPlant(0.0)
    arm_model.add_arm(plant)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    out = np.empty_like(grid)
    for k in range(grid.shape[0]):
        plant.SetPositions(ctx, grid[k])
        out[k] = plant.CalcGravityGeneralizedForces(ctx)
    return out


def residuals(model: ServoModel, data: GapData, skip=()) -> list:
    """Measured - predicted per channel (``GapData.channel_stamps``)."""
    grid = link_grid(model, data, skip=skip)
    pred = predict_readings(model, data, grid=grid, skip=tuple(skip) + ("gravity_sag",))
    if data.has_camera:
        pred = pred + predict_camera(model, data, grid)
    return [r - p for r, p in zip(data.measured, pred)]


def rms_per_joint(res: list, masks: list) -> np.ndarray:
    return np.array([math.sqrt(np.mean(r[m] ** 2)) if m.any() else math.nan for r, m in zip(res, masks)])


def max_per_joint(res: list, masks: list) -> np.ndarray:
    return np.array([float(np.max(np.abs(r[m]))) if m.any() else math.nan for r, m in zip(res, masks)])


def pooled_rms(res: list, masks: list) -> float:
    s = sum(float(np.sum(r[m] ** 2)) for r, m in zip(res, masks))
    n = sum(int(m.sum()) for m in masks)
    return math.sqrt(s / max(n, 1))


# ------------------------------------------------------------------ fitting

@dataclass
class FitResult:
    """One candidate: the model with it, its fitted parameters, and scores."""

    name: str
    model: ServoModel
    params: dict
    train_rms: float
    test_rms: float
    ratio: float  # held-out RMS after / before
    score: float
    num_params: int
    seconds: float


def fit_candidate(name: str, base: ServoModel, data: GapData, max_nfev: int = 40, refit: bool = False,
                  bounds=None) -> FitResult:
    """Fit ``name`` on the training part, the effects already in ``base`` held
    (``refit``: refitted with it, from their values). ``bounds``: (effect,
    param) -> (lower, upper) replacing the ``Param``'s search bounds."""
    bounds = bounds or {}
    t_start = _time.perf_counter()
    n = data.num_joints
    eff = EFFECTS[name]()
    model = base
    if not eff.smooth:
        model = model.with_effect(name, eff.fit_direct(data, base))
    # Smooth parameters to fit: (effect, param, joint) blocks.
    fit_names = [k for k in model.effects if EFFECTS[k].smooth] if refit else []
    if eff.smooth:
        fit_names.append(name)
    specs, x0 = _param_specs(model, fit_names, bounds, n)
    offsets = np.concatenate([[0], np.cumsum([sp[4] for sp in specs])]).astype(int)
    skip = [k for k in model.effects if not EFFECTS[k].smooth]
    train = data.mask("train")
    if specs:
        build = _model_builder(model, fit_names, specs, offsets, n)
        fitted = _fit_smooth(name, eff, model, data, build, specs, offsets, x0, skip, train, max_nfev, refit,
                             bounds)
    else:
        fitted = model
    return _scored(name, eff, base, fitted, data, train, t_start)


def _param_specs(model: ServoModel, fit_names: list, bounds: dict, n: int) -> tuple[list, list]:
    """The parameters to fit, as (effect, param, lower, upper, size) with size
    n (per joint) or 1 (shared by the joints), and their start values scaled
    to [0, 1] between the bounds (the model's values, else the ``Param``'s init)."""
    specs = []
    x0 = []
    for en in fit_names:
        size = 1 if EFFECTS[en].shared else n
        for p in EFFECTS[en].params:
            lo, hi = bounds.get((en, p.name), (p.lower, p.upper))
            cur = np.asarray(model.effects[en][p.name], dtype=float)[:size] if en in model.effects \
                else np.full(size, p.init)
            specs.append((en, p.name, lo, hi, size))
            x0.append(np.clip((cur - lo) / (hi - lo), 0.0, 1.0))
    return specs, x0


def _model_builder(model: ServoModel, fit_names: list, specs: list, offsets: np.ndarray, n: int):
    """The map from scaled parameters ``z`` to the model they stand for: the
    effects not fitted as in ``model``, the fitted ones from ``z``."""

    def build(z):
        eff_all = {k: v for k, v in model.effects.items() if k not in fit_names}
        vals = {}
        for i, (en, pn, lo, hi, size) in enumerate(specs):
            v = lo + (hi - lo) * z[offsets[i]:offsets[i + 1]]
            vals.setdefault(en, {})[pn] = np.full(n, v[0]) if size == 1 else v
        for en in fit_names:
            eff_all[en] = vals[en]
        return ServoModel(model.tau, model.period, model.t_proprio, eff_all)

    return build


def _fit_smooth(name, eff, model: ServoModel, data: GapData, build, specs: list, offsets: np.ndarray, x0: list,
                skip: list, train: list, max_nfev: int, refit: bool, bounds: dict) -> ServoModel:
    """Least squares from each start on the training residuals, the best
    solution polished."""
    n = data.num_joints

    def fun(z):
        res = residuals(build(z), data, skip=skip)
        return np.concatenate([r[mk] for r, mk in zip(res, train)])

    z0 = np.concatenate(x0)
    rows = [int(m.sum()) for m in train]
    roff = np.concatenate([[0], np.cumsum(rows)]).astype(int)
    last = {}

    def cached(z):
        # the Jacobian's r0 is the residual least_squares has just taken at
        # the same z: one replay saved per iteration
        if "z" not in last or not np.array_equal(last["z"], z):
            last["z"], last["r"] = z.copy(), fun(z)
        return last["r"]

    jac = _forward_jacobian(fun, cached, specs, offsets, rows, roff, n)
    best = None
    direct = eff.start_values(data, model) + grid_start(name, model, data, skip)
    for z in _starts(z0, specs, offsets, name, direct):
        sol = least_squares(cached, z, jac=jac, bounds=(0.0, 1.0), x_scale=1.0, max_nfev=max_nfev,
                            method="trf", tr_solver="exact")
        if best is None or sol.cost < best.cost:
            best = sol
    return _polish(name, build(best.x), data, skip, alternatives=direct if not refit else (),
                   bounds=bounds)


def _forward_jacobian(fun, cached, specs: list, offsets: np.ndarray, rows: list, roff: np.ndarray, n: int):
    """The Jacobian of the training residuals by forward differences, one
    replay per parameter and not per (parameter, joint)."""

    def jac(z):
        # Forward differences, one replay per parameter and not per
        # (parameter, joint): the joints do not interact, so a step of
        # every joint's value at once gives each joint's column from its
        # own rows. The same evaluations as scipy's ``jac_sparsity``
        # grouping, but a dense Jacobian (a few columns, ~10^4 rows)
        # solved exactly: scipy's sparse path (lsmr, and building the
        # sparsity) cost more than the replays on a 25 s log.
        r0 = cached(z)
        J = np.zeros((r0.size, z.size))
        for i, sp in enumerate(specs):
            cols = np.arange(offsets[i], offsets[i + 1])
            step = np.where(z[cols] + JAC_STEP > 1.0, -JAC_STEP, JAC_STEP)
            zp = z.copy()
            zp[cols] += step
            d = fun(zp) - r0
            for c in range(len(rows)):  # channel c belongs to joint c % n (readings, then camera)
                k = 0 if sp[4] == 1 else c % n
                J[roff[c]:roff[c + 1], cols[k]] = d[roff[c]:roff[c + 1]] / step[k]
        return J

    return jac


def _scored(name: str, eff, base: ServoModel, fitted: ServoModel, data: GapData, train: list,
            t_start: float) -> FitResult:
    """The fit's result: effects in their order, RMS on each part, the
    held-out ratio and the penalised score."""
    n = data.num_joints
    # restore the order: effects already in the base first
    order = [k for k in base.effects] + [name]
    fitted = ServoModel(fitted.tau, fitted.period, fitted.t_proprio, {k: fitted.effects[k] for k in order})
    res = residuals(fitted, data)
    test = data.mask("test")
    before = pooled_rms(residuals(base, data), test)
    after = pooled_rms(res, test)
    ratio = after / before if before > 0 else 1.0
    k = len(eff.params)
    return FitResult(name, fitted, fitted.effects[name], pooled_rms(res, train), after, ratio,
                     ratio * (1.0 + PENALTY_PER_PARAM * k), k * (1 if eff.shared else n), _time.perf_counter() - t_start)


PENALTY_PER_PARAM = 0.02
JAC_STEP = 1e-3  # forward-difference step in the scaled parameters ([0, 1] between the bounds)


# Passes from coarse to fine: a saturation's limit fitted to within ~0.01 %.
# Why so fine: under an acceleration limit a joint's velocity deficit
# integrates, so a limit 1 % off leaves a residual ~4x the sensor noise and
# 0.03 % off still ~1.4x, which a second, spurious effect then "explains"
# (the refit with it moves the limit): seen in 9 of 15 benchmark logs with a
# hidden acceleration saturation when the finest pass was 1.5 %.
POLISH_FACTORS = ((0.6, 0.75, 0.87, 0.94, 1.06, 1.15, 1.3, 1.6), (0.97, 0.985, 1.015, 1.03),
                  (0.993, 0.996, 1.004, 1.007), (0.998, 0.999, 1.001, 1.002),
                  (0.9993, 0.9996, 1.0004, 1.0007), (0.9998, 0.9999, 1.0001, 1.0002))


def _polish(name: str, model: ServoModel, data: GapData, skip=(), alternatives=(), bounds=None) -> ServoModel:
    """Refine the candidate's ``Param.polish`` parameters (thresholds and
    limits with no useful finite-difference gradient: stiction's breakaway, a
    saturation's limit) by a local search per joint around the least-squares
    result, the others held."""
    eff = EFFECTS[name]
    pols = [p for p in eff.params if p.polish]
    if not pols or eff.shared:
        return model
    n = data.num_joints
    train = data.mask("train")

    def sse(m):
        out = np.zeros(n)
        for c, (r, mk) in enumerate(zip(residuals(m, data, skip=skip), train)):
            out[c % n] += float(np.sum(r[mk] ** 2))
        return out

    # A least-squares step is accepted on the total cost, so it may worsen a
    # joint whose cost is jagged in the parameter: keep, per joint, the
    # better of the fit and its start (the grid's best).
    cur = {k: np.asarray(v, dtype=float) for k, v in model.effects[name].items()}
    cur_sse = sse(model)
    for alt in alternatives:
        vals = {k: np.broadcast_to(np.asarray(alt.get(k, cur[k]), dtype=float), (n,)) for k in cur}
        e = sse(model.with_effect(name, vals))
        better = e < cur_sse
        cur = {k: np.where(better, vals[k], cur[k]) for k in cur}
        cur_sse = np.where(better, e, cur_sse)
    model = model.with_effect(name, cur)

    for p, factors in ((p, f) for f in POLISH_FACTORS for p in pols):
        cur = {k: np.asarray(v, dtype=float) for k, v in model.effects[name].items()}
        best_sse, best = sse(model), cur[p.name].copy()
        for f in factors:
            trial = dict(cur)
            trial[p.name] = np.clip(cur[p.name] * f, *(bounds or {}).get((name, p.name), (p.lower, p.upper)))
            e = sse(model.with_effect(name, trial))
            better = e < best_sse
            best_sse = np.where(better, e, best_sse)
            best = np.where(better, trial[p.name], best)
        cur[p.name] = best
        model = model.with_effect(name, cur)
    return model


def grid_start(name: str, model: ServoModel, data: GapData, skip=()) -> list:
    """The best point per joint (for a shared parameter: overall) of the
    candidate's ``Effect.grid`` on the training part, the other effects of
    ``model`` held; ``[]`` without a grid. Every grid point is one replay of
    all joints at once, since the joints do not interact."""
    import itertools

    eff = EFFECTS[name]
    if not eff.grid:
        return []
    n = data.num_joints
    keys = list(eff.grid)
    train = data.mask("train")
    base = ServoModel(model.tau, model.period, model.t_proprio,
                      {k: v for k, v in model.effects.items() if k != name})
    best_sse = np.full(n, np.inf)
    best = {k: np.zeros(n) for k in keys}
    for combo in itertools.product(*[eff.grid[k] for k in keys]):
        vals = dict(zip(keys, combo))
        for k, ref in eff.grid_relative.items():
            vals[k] = vals[k] * vals[ref]
        res = residuals(base.with_effect(name, {k: np.full(n, v) for k, v in vals.items()}), data, skip=skip)
        sse = np.zeros(n)
        for c, (r, mk) in enumerate(zip(res, train)):
            sse[c % n] += float(np.sum(r[mk] ** 2))
        if eff.shared:
            sse = np.full(n, sse.sum())
        better = sse < best_sse
        best_sse = np.where(better, sse, best_sse)
        for k in keys:
            best[k] = np.where(better, vals[k], best[k])
    return [best]


def _starts(z0, specs, offsets, name, direct=None):
    """Direct estimates of the candidate's parameters (``Effect.start_values``,
    the grid's best) if it has any, else the first start (initial guesses or
    the current values) and the candidate's extra starts (``Param.starts``)."""
    eff = EFFECTS[name]

    def with_values(values):
        z = z0.copy()
        for k, (en, pn, lo, hi, size) in enumerate(specs):
            if en == name and pn in values:
                v = np.atleast_1d(np.asarray(values[pn], dtype=float))
                v = np.full(size, v[0]) if v.size == 1 else v[:size]
                z[offsets[k]:offsets[k + 1]] = np.clip((v - lo) / (hi - lo), 0.0, 1.0)
        return z

    if direct:
        for values in direct:
            yield with_values(values)
        return
    yield z0
    extra = [p.starts for p in eff.params]
    if not any(extra):
        return
    for i in range(max(len(e) for e in extra)):
        yield with_values({p.name: p.starts[i] if i < len(p.starts) else p.init for p in eff.params})


@dataclass
class CandidateSet:
    """A set of effects added to the nominal model, its parameters fitted
    together (``joint``; else the last one fitted with the others held, a
    screening), scored on the held-out part against the nominal model."""

    names: tuple  # in the order added
    model: ServoModel
    train_rms: float
    test_rms: float
    ratio: float  # held-out RMS with the set / without any
    score: float  # ratio x (1 + penalty per parameter)
    num_params: int  # of all joints
    joint: bool
    parent: frozenset = frozenset()
    bounds: dict = field(default_factory=dict)  # (effect, param) -> (lower, upper) the fit used
    widened: list = field(default_factory=list)  # (effect, param) whose search bound was widened and refitted

    @property
    def name(self) -> str:
        return "+".join(self.names) or "(none)"

    @property
    def key(self) -> frozenset:
        return frozenset(self.names)

    @property
    def params(self) -> dict:
        return {k: self.model.effects[k] for k in self.names}


@dataclass
class GapStep:
    """One size of the search: the sets of that many effects, best first."""

    candidates: list  # CandidateSet, jointly fitted ones first (by score), then screenings (by score)
    accepted: Optional[CandidateSet]  # the best set of this size that each of its effects earns, or None
    test_rms_before: float  # the nominal model's held-out RMS


@dataclass
class GapResult:
    """The whole analysis: the search, the chosen set, its look-alikes."""

    nominal: ServoModel
    final: ServoModel
    steps: list
    data: GapData
    characterisation: dict = field(default_factory=dict)
    drake: Optional[tuple] = None  # (before, after) Drake re-simulation tables, set by report.write_report
    warnings: list = field(default_factory=list)  # about the log (text), e.g. data.check_joint_range's
    chosen: Optional[CandidateSet] = None  # None: no effect needed
    lookalikes: list = field(default_factory=list)  # CandidateSet scoring within LOOKALIKE_MARGIN of the chosen
    ranking: list = field(default_factory=list)  # the jointly fitted sets that each of their effects earns, best first

    @property
    def found(self) -> list:
        return list(self.chosen.names) if self.chosen is not None else []

    def table(self, model: ServoModel, part: str = "test") -> dict:
        """Per joint RMS and max of the readings' residual on ``part``, the
        camera's per joint RMS (with frames), and the RMS pooled over all channels."""
        res = residuals(model, self.data)
        m = self.data.mask(part)
        n = self.data.num_joints
        out = {"rms": rms_per_joint(res[:n], m[:n]), "max": max_per_joint(res[:n], m[:n]),
               "pooled_rms": pooled_rms(res, m)}
        if self.data.has_camera:
            out["camera_rms"] = rms_per_joint(res[n:], m[n:])
        return out


def check_options(min_improvement, max_effects) -> tuple[float, int]:
    """``min_improvement`` a fraction in [0, 1) (below 0 an effect that makes
    the held-out residual worse would be accepted; 1 or more accepts none)
    and ``max_effects`` an integer >= 1, or a ``ValueError`` naming them as
    the ``rtvla gap`` flags do."""

    ok = (isinstance(min_improvement, numbers.Real) and not isinstance(min_improvement, bool)
          and 0.0 <= min_improvement < 1.0)
    if not ok:
        raise ValueError(f"--min-improvement must be a fraction in [0, 1) (the share of the held-out RMS an effect "
                         f"must cut, e.g. 0.1), got {min_improvement!r}")
    return float(min_improvement), whole_number(max_effects, "--max-effects", 1)


BEAM_WIDTH = 3  # sets of each size grown further
SCREEN_EXTRA = 3  # candidates screened on the beam's other members: this many best singles and best on the leader
REFIT_TOP = 3  # screened sets of each size refitted jointly (all their parameters together) ...
REFIT_PER_PARENT = 2  # ... and the best this many grown from each set of the beam
LOOKALIKE_MARGIN = 0.10  # another explanation whose score is within 10 % of the chosen one's: too close to call


def _set_from_fit(f: FitResult, names: tuple, data: GapData, before: float, joint: bool, parent: frozenset,
                  bounds=None) -> CandidateSet:
    n = data.num_joints
    k = sum(len(EFFECTS[e].params) * (1 if EFFECTS[e].shared else n) for e in names)
    per_joint = sum(len(EFFECTS[e].params) for e in names)
    ratio = f.test_rms / before if before > 0 else 1.0
    return CandidateSet(tuple(names), f.model, f.train_rms, f.test_rms, ratio,
                        ratio * (1.0 + PENALTY_PER_PARAM * per_joint), k, joint, parent, dict(bounds or {}))


def _fit_set(names: tuple, data: GapData, nominal: ServoModel, fitted: dict, before: float, max_nfev: int,
             bounds=None) -> CandidateSet:
    """The set ``names`` fitted jointly: grown from its best fitted subset
    one smaller (the nominal model for a single), all parameters refitted."""
    if len(names) == 1:
        f = fit_candidate(names[0], nominal, data, max_nfev=max_nfev, bounds=bounds)
        return _set_from_fit(f, names, data, before, True, frozenset(), bounds)
    subs = [fitted[k] for k in (frozenset(names) - {e} for e in names) if k in fitted]
    parent = min(subs, key=lambda c: c.score) if subs else _fit_set(names[:-1], data, nominal, fitted, before,
                                                                    max_nfev)
    last = next(e for e in names if e not in parent.names)
    f = fit_candidate(last, parent.model, data, max_nfev=max_nfev, refit=True, bounds=bounds)
    return _set_from_fit(f, parent.names + (last,), data, before, True, parent.key, bounds)


def _earned(c: CandidateSet, fitted: dict, min_improvement: float) -> bool:
    """Does each effect of ``c`` earn its place: without it (the best fit of
    the rest that was made), the held-out RMS is higher by more than
    ``min_improvement`` of what remains?"""
    for e in c.names:
        sub = fitted.get(c.key - {e})
        if sub is not None and not c.test_rms <= (1.0 - min_improvement) * sub.test_rms:
            return False
    return True


def analyse_gap(data: GapData, nominal: ServoModel, candidates=None, min_improvement: float = 0.10,
                max_effects: int = 3, max_nfev: int = 25, beam_width: int = BEAM_WIDTH) -> GapResult:
    """The joint search over sets of effects (``search``); ``min_improvement``,
    ``max_effects``: see ``check_options``. BLAS runs on one thread: its
    matrices here are small (a few columns), and on a shared machine its
    threads cost far more than they give."""
    min_improvement, max_effects = check_options(min_improvement, max_effects)
    with threadpool_limits(limits=1, user_api="blas"):
        return search(data, nominal, candidates, min_improvement, max_effects, max_nfev, beam_width)


def search(data: GapData, nominal: ServoModel, candidates, min_improvement: float, max_effects: int,
           max_nfev: int, beam_width: int) -> GapResult:
    """A beam over sets of effects.

    Size 1: every candidate fitted alone. Size r + 1: each of the
    ``beam_width`` best sets of size r that each of their effects earns
    (``_earned``) is grown by one effect, fitted with the set's parameters
    held (a screening): the leader by every candidate, the others by the
    ``SCREEN_EXTRA`` best singles, the leader's best additions and the beam's
    own effects; the ``REFIT_TOP`` best screened sets and the
    ``REFIT_PER_PARENT`` best of each parent are then refitted jointly,
    every parameter of the set together. The search stops at
    ``max_effects`` or when no set of a size is earned. The answer: among
    the jointly fitted, earned sets and the empty set (score 1), the lowest
    score; the sets within ``LOOKALIKE_MARGIN`` of it that are not its
    subsets or supersets are its look-alikes. A chosen set or look-alike
    with a parameter at a search bound that is only a search convenience
    (``Param.widen``) is refitted with the wider bounds first."""
    names = [c for c in (candidates or list(EFFECTS)) if not (EFFECTS[c].needs_gravity and data.gravity is None)
             and not (EFFECTS[c].needs_camera and not data.has_camera)]
    test = data.mask("test")
    before = pooled_rms(residuals(nominal, data), test)
    # key -> jointly fitted CandidateSet; the empty set is the nominal model
    fitted = {frozenset(): CandidateSet((), nominal, pooled_rms(residuals(nominal, data), data.mask("train")),
                                        before, 1.0, 1.0, 0, True)}
    steps = []
    singles = sorted((_fit_set((c,), data, nominal, fitted, before, max_nfev) for c in names),
                     key=lambda c: c.score)
    singles = _tie_break(singles, data)
    for c in singles:
        fitted[c.key] = c
    single_rank = [c.names[0] for c in singles]
    level = singles
    for size in range(1, max_effects + 1):
        earned = [c for c in level if c.joint and _earned(c, fitted, min_improvement)]
        steps.append(GapStep(level, earned[0] if earned else None, before))
        if not earned or size == max_effects:
            break
        beam = earned[:beam_width]
        screened = {}
        for i, parent in enumerate(beam):
            if i == 0:
                adds = names
            else:
                lead = sorted((c for c in screened.values() if c.parent == beam[0].key), key=lambda c: c.score)
                adds = (single_rank[:SCREEN_EXTRA] + [c.names[-1] for c in lead[:SCREEN_EXTRA]]
                        + [e for b in beam for e in b.names])
            for e in dict.fromkeys(adds):
                key = parent.key | {e}
                if e in parent.names or key in screened or key in fitted or _excluded(e, parent.model):
                    continue
                f = fit_candidate(e, parent.model, data, max_nfev=max_nfev)
                screened[key] = _set_from_fit(f, parent.names + (e,), data, before, False, parent.key)
        ranked = sorted(screened.values(), key=lambda c: c.score)
        # The best screenings overall and the best of each parent: a set
        # held at its own fit may hide what a joint refit of it with one
        # more effect shows (a lag fitted alone absorbs part of a dead time).
        todo = ranked[:REFIT_TOP] + [c for b in beam
                                     for c in [x for x in ranked if x.parent == b.key][:REFIT_PER_PARENT]]
        todo = list({c.key: c for c in todo}.values())
        refitted = []
        for c in todo:
            f = fit_candidate(c.names[-1], fitted[c.parent].model, data, max_nfev=max_nfev, refit=True)
            j = _set_from_fit(f, c.names, data, before, True, c.parent)
            fitted[j.key] = j
            refitted.append(j)
        refitted = _tie_break(sorted(refitted, key=lambda c: c.score), data)
        level = refitted + [c for c in ranked if c.key not in fitted]
    ranking = sorted((c for c in fitted.values() if c.names and _earned(c, fitted, min_improvement)),
                     key=lambda c: c.score)
    chosen, lookalikes = _choose(ranking, data, nominal, fitted, before, max_nfev)
    result = GapResult(nominal, chosen.model if chosen else nominal, steps, data, characterise(nominal, data),
                       chosen=chosen, lookalikes=lookalikes, ranking=ranking)
    return result


def _choose(ranking: list, data, nominal, fitted, before, max_nfev):
    """The best earned set and its look-alikes, after widening convenience bounds (``search``)."""
    if not ranking:
        return None, []
    ranking = _tie_break(ranking, data)

    def close(c, best):
        return (c.score <= best.score * (1.0 + LOOKALIKE_MARGIN) and not c.key <= best.key
                and not c.key >= best.key)

    best = ranking[0]
    group = [best] + [c for c in ranking[1:] if close(c, best)]
    group = [_widened(c, data, nominal, fitted, before, max_nfev) for c in group]
    group = _tie_break(sorted(group, key=lambda c: c.score), data)
    best = group[0]
    return best, [c for c in group[1:] if close(c, best)]


def _widened(c: CandidateSet, data, nominal, fitted, before, max_nfev) -> CandidateSet:
    """``c`` refitted with the wider bounds (``Param.widen``) of every
    parameter fitted at a search bound that is only a search convenience;
    ``c`` itself if there is none."""

    wide = dict(c.bounds)
    for e in c.names:
        for pname, side, _, _ in bound_flags(e, c.model.effects[e], c.bounds):
            p = next(q for q in EFFECTS[e].params if q.name == pname)
            lo, hi = wide.get((e, pname), (p.lower, p.upper))
            if p.widen:
                lo, hi = (p.widen[0], hi) if side == "lower" else (lo, p.widen[1])
            if (lo, hi) != wide.get((e, pname), (p.lower, p.upper)):
                wide[(e, pname)] = (lo, hi)
    if wide == c.bounds:
        return c
    names = c.names
    parent = fitted.get(c.parent)
    if parent is None:  # a single: refitted from the nominal model
        f = fit_candidate(names[0], nominal, data, max_nfev=max_nfev, bounds=wide)
    else:
        f = fit_candidate(names[-1], parent.model, data, max_nfev=max_nfev, refit=True, bounds=wide)
    out = _set_from_fit(f, names, data, before, True, c.parent, wide)
    out.widened = sorted(set(wide) - set(c.bounds))
    return out


# Tie-break between the two leading candidates (``_tie_break``).
TIE_SCORE = 0.03  # scores within 3 % of each other: too close to call on the whole held-out part
TIE_FRACTION = 0.05  # the held-out samples where the two predictions differ most
TIE_MARGIN = 0.10  # the candidate with more parameters must be this much better there


def _tie_break(fits: list, data: GapData) -> list:
    """When the two leading candidates score within ``TIE_SCORE``, judge them
    where they disagree: on the ``TIE_FRACTION`` of held-out samples where
    their predictions differ most, the one whose residual RMS is lower there
    leads (the one with more parameters only if lower by ``TIE_MARGIN``).

    Why: alternatives such as Coulomb friction and stiction predict the same
    almost everywhere and differ only briefly (the breakaway after a stop);
    over the whole held-out part those moments are drowned by noise, where
    they happen they are not."""
    if len(fits) < 2 or not (fits[1].score <= fits[0].score * (1 + TIE_SCORE)):
        return fits
    a, b = fits[0], fits[1]
    test = data.mask("test")
    ra = np.concatenate([r[m] for r, m in zip(residuals(a.model, data), test)])
    rb = np.concatenate([r[m] for r, m in zip(residuals(b.model, data), test)])
    diff = np.abs(ra - rb)  # = |prediction a - prediction b|
    k = max(int(TIE_FRACTION * diff.size), 20)
    if diff.size < 2 * k or np.partition(diff, -k)[-k] <= 0:
        return fits
    sel = diff >= np.partition(diff, -k)[-k]
    rms_a, rms_b = math.sqrt(np.mean(ra[sel] ** 2)), math.sqrt(np.mean(rb[sel] ** 2))
    simple, rich = (a, b) if a.num_params <= b.num_params else (b, a)
    rms_simple, rms_rich = (rms_a, rms_b) if simple is a else (rms_b, rms_a)
    margin = TIE_MARGIN if rich.num_params > simple.num_params else 0.0
    winner = rich if rms_rich < (1 - margin) * rms_simple else simple
    if winner is a:
        return fits
    return [b, a] + fits[2:]

# Alternatives to one another: a model takes at most one of each group.
EXCLUSIVE = [{"lag_tau", "second_order"}, {"coulomb_friction", "stiction"}]


def _excluded(c: str, model: ServoModel) -> bool:
    return any(c in g and any(o in model.effects for o in g if o != c) for g in EXCLUSIVE)


# ------------------------------------------------------------- characterise

def characterise(model: ServoModel, data: GapData) -> dict:
    """Where and when the nominal replay disagrees: per joint, the residual's
    RMS, max and its time, its correlation with the replayed velocity,
    acceleration, direction of motion and gravity load, the RMS near direction
    reversals against elsewhere, the time shift that best aligns replay and
    measurement, and the residual's dominant frequency."""
    grid = simulate_grid(model, data.y_grid, data.q0)
    pred = predict_readings(model, data, grid=grid)
    h = model.period
    out = []
    for j in range(data.num_joints):
        t, r = data.t_reported[j], data.reported[j] - pred[j]
        tg = data.t0 + h * np.arange(grid.shape[0]) + model.t_proprio
        v = np.interp(t, tg[1:], np.diff(grid[:, j]) / h)
        acc = np.interp(t, tg[2:], np.diff(grid[:, j], 2) / h ** 2)

        def corr(x):
            if np.std(x) < 1e-12 or np.std(r) < 1e-15:
                return 0.0
            return float(np.corrcoef(x, r)[0, 1])

        sv = np.sign(v) * (np.abs(v) > 0.02)
        rev_t = t[1:][np.diff(sv) != 0] if sv.size > 1 else np.array([])
        near = np.zeros(t.size, dtype=bool)
        for tr in rev_t[:2000]:
            near |= (t >= tr) & (t < tr + 0.25)
        d = dict(rms=float(np.sqrt(np.mean(r ** 2))), max=float(np.max(np.abs(r))),
                 t_max=float(t[np.argmax(np.abs(r))]), corr_velocity=corr(v), corr_acceleration=corr(acc),
                 corr_direction=corr(sv),
                 corr_gravity=corr(np.interp(t, tg, data.gravity[:, j])) if data.gravity is not None else 0.0,
                 rms_near_reversals=float(np.sqrt(np.mean(r[near] ** 2))) if near.any() else math.nan,
                 rms_elsewhere=float(np.sqrt(np.mean(r[~near] ** 2))) if (~near).any() else math.nan)
        # time shift: slide the prediction, keep the best
        shifts = np.arange(-0.05, 0.0501, 0.002)
        errs = [np.mean((data.reported[j] - np.interp(t - s, t, pred[j])) ** 2) for s in shifts]
        d["best_shift"] = float(shifts[int(np.argmin(errs))])
        # dominant frequency of the residual (resampled at 5 ms)
        tu = np.arange(t[0], t[-1], 0.005)
        ru = np.interp(tu, t, r)
        ru = ru - ru.mean()
        if ru.size > 16:
            spec = np.abs(np.fft.rfft(ru * np.hanning(ru.size)))
            f = np.fft.rfftfreq(ru.size, 0.005)
            d["dominant_frequency"] = float(f[1 + int(np.argmax(spec[1:]))])
        else:
            d["dominant_frequency"] = math.nan
        out.append(d)
    return {"joints": out}
