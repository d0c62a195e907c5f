"""Replay, characterise, fit candidate effects, rank them, and add them in turn.

Split: the first ``train_fraction`` (default 60 %) of the log's time is the
training part, the rest is held out. The replay runs over the whole log (the
commands are inputs), residuals are scored on each part separately.

Fitting: each candidate effect's parameters (per joint; from the second
round on together with those of the effects already accepted, refitted from
their values, since a first effect fitted alone absorbs part of a second
one) are fitted on
the training part with ``scipy.optimize.least_squares`` (bounded, in
parameters scaled to [0, 1], finite differences with a block-diagonal
Jacobian sparsity since the joints do not interact). Effects that are not
smooth (quantisation) are estimated directly and left out while others fit.

Ranking: by the held-out residual RMS ratio (after / before the candidate)
plus a penalty of ``penalty_per_param`` per parameter per joint (default
0.02: a second parameter must buy 2 % more reduction), i.e. an AIC/BIC-like
trade scored on data the fit did not see.

Stopping: the best candidate is accepted if it reduces the held-out RMS by at
least ``min_improvement`` (default 10 %) of what remains; otherwise the
answer is "no (further) effect needed". At most ``max_effects`` rounds.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from rtvla.analysis.gap.model import EFFECTS, ServoModel, command_grid, predict_readings, simulate_grid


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

    @property
    def num_joints(self) -> int:
        return len(self.reported)

    def mask(self, part: str) -> list:
        if part == "train":
            return [t < self.t_split for t in self.t_reported]
        if part == "test":
            return [t >= self.t_split for t in self.t_reported]
        return [np.ones(t.size, dtype=bool) for t in self.t_reported]


def prepare(log, period: float, t_proprio: float, train_fraction: float = 0.6, gravity_fn=None,
            tau: float = 0.15) -> GapData:
    """A ``GapData`` from an ``ArmLog``: the servo grid starts at the first
    command, the arm rests at its first reading before that."""
    t0 = min(float(t[0]) for t in log.t_commanded)
    t_end = max(float(t[-1]) for t in log.t_reported)
    K = int(math.ceil((t_end - t0) / period)) + 1
    y = np.column_stack([command_grid(tc, c, t0, period, K) for tc, c in zip(log.t_commanded, log.commanded)])
    q0 = np.array([r[0] for r in log.reported])
    t_start = min(float(t[0]) for t in log.t_reported)
    data = GapData(t0, y, q0, [np.asarray(t) for t in log.t_reported], [np.asarray(r) for r in log.reported],
                   t_start + train_fraction * (t_end - t_start))
    if gravity_fn is not None:
        grid = simulate_grid(ServoModel(tau, period, t_proprio), y, q0)
        data.gravity = gravity_fn(grid)
    return data


def arm_gravity(grid: np.ndarray) -> np.ndarray:
    """Gravity generalized forces (N m) of the arm model along ``grid`` (K+1, 6)."""
    from pydrake.multibody.plant import MultibodyPlant

    from rtvla.models import arm as arm_model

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
    pred = predict_readings(model, data, skip=skip)
    return [r - p for r, p in zip(data.reported, pred)]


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


def fit_candidate(name: str, base: ServoModel, data: GapData, max_nfev: int = 40, refit: bool = False) -> FitResult:
    """Fit ``name`` on the training part, the effects already in ``base`` held
    (``refit``: refitted with it, from their values)."""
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
    specs = []
    x0 = []
    for en in fit_names:
        for p in EFFECTS[en].params:
            lo, hi = p.lower, p.upper
            cur = model.effects[en][p.name] if en in model.effects else np.full(n, p.init)
            specs.append((en, p.name, lo, hi))
            x0.append(np.clip((cur - lo) / (hi - lo), 0.0, 1.0))
    skip = [k for k in model.effects if not EFFECTS[k].smooth]
    train = data.mask("train")
    test = data.mask("test")

    def build(z):
        m = ServoModel(model.tau, model.period, model.t_proprio, {k: v for k, v in model.effects.items()
                                                                  if k not in fit_names})
        vals = {}
        for i, (en, pn, lo, hi) in enumerate(specs):
            vals.setdefault(en, {})[pn] = lo + (hi - lo) * z[i * n:(i + 1) * n]
        eff_all = dict(m.effects)
        for en in fit_names:
            eff_all[en] = vals[en]
        # keep the original order: accepted effects first, candidate last
        return ServoModel(m.tau, m.period, m.t_proprio, eff_all)

    def fun(z):
        res = residuals(build(z), data, skip=skip)
        return np.concatenate([r[mk] for r, mk in zip(res, train)])

    if specs:
        z0 = np.concatenate(x0)
        rows = [int(m.sum()) for m in train]
        offs = np.concatenate([[0], np.cumsum(rows)])
        S = lil_matrix((offs[-1], z0.size), dtype=int)
        for i in range(len(specs)):
            for j in range(n):
                S[offs[j]:offs[j + 1], i * n + j] = 1
        best = None
        for z in _starts(z0, specs, name, n):
            sol = least_squares(fun, z, bounds=(0.0, 1.0), jac_sparsity=S, diff_step=1e-3, x_scale=1.0,
                                max_nfev=max_nfev, method="trf")
            if best is None or sol.cost < best.cost:
                best = sol
        fitted = build(best.x)
    else:
        fitted = model
    # restore the order: effects already in the base first
    order = [k for k in base.effects] + [name]
    fitted = ServoModel(fitted.tau, fitted.period, fitted.t_proprio, {k: fitted.effects[k] for k in order})
    res = residuals(fitted, data)
    before = pooled_rms(residuals(base, data), test)
    after = pooled_rms(res, test)
    ratio = after / before if before > 0 else 1.0
    k = len(eff.params)
    return FitResult(name, fitted, fitted.effects[name], pooled_rms(res, train), after, ratio,
                     ratio + PENALTY_PER_PARAM * k, k * n, _time.perf_counter() - t_start)


PENALTY_PER_PARAM = 0.02


def _starts(z0, specs, name, n):
    """The first start, then the candidate's extra starts (``Param.starts``)."""
    yield z0
    eff = EFFECTS[name]
    extra = [p.starts for p in eff.params]
    if not any(extra):
        return
    for i in range(max(len(e) for e in extra)):
        z = z0.copy()
        for k, (en, pn, lo, hi) in enumerate(specs):
            if en != name:
                continue
            p = next(p for p in eff.params if p.name == pn)
            v = p.starts[i] if i < len(p.starts) else p.init
            z[k * n:(k + 1) * n] = (v - lo) / (hi - lo)
        yield z


@dataclass
class GapStep:
    """One round of the greedy loop."""

    candidates: list  # FitResult, best first
    accepted: Optional[FitResult]
    test_rms_before: float


@dataclass
class GapResult:
    """The whole analysis: the rounds, the final model, residuals before and after."""

    nominal: ServoModel
    final: ServoModel
    steps: list
    data: GapData
    characterisation: dict = field(default_factory=dict)

    @property
    def found(self) -> list:
        return [s.accepted.name for s in self.steps if s.accepted is not None]

    def table(self, model: ServoModel, part: str = "test") -> dict:
        res = residuals(model, self.data)
        m = self.data.mask(part)
        return {"rms": rms_per_joint(res, m), "max": max_per_joint(res, m), "pooled_rms": pooled_rms(res, m)}


def analyse_gap(data: GapData, nominal: ServoModel, candidates=None, min_improvement: float = 0.10,
                max_effects: int = 3, max_nfev: int = 40) -> GapResult:
    """The greedy loop (module docstring)."""
    names = [c for c in (candidates or list(EFFECTS)) if not (EFFECTS[c].needs_gravity and data.gravity is None)]
    model = nominal
    steps = []
    for _ in range(max_effects):
        before = pooled_rms(residuals(model, data), data.mask("test"))
        left = [c for c in names if c not in model.effects and not _excluded(c, model)]
        if not left:
            break
        # from the second round on, the accepted effects are refitted with each
        # candidate (a first effect fitted alone absorbs part of a second one)
        fits = sorted((fit_candidate(c, model, data, max_nfev=max_nfev, refit=bool(model.effects)) for c in left),
                      key=lambda f: f.score)
        best = fits[0]
        ok = best.ratio <= 1.0 - min_improvement
        steps.append(GapStep(fits, best if ok else None, before))
        if not ok:
            break
        model = best.model
    return GapResult(nominal, model, steps, data, characterise(nominal, data))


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
