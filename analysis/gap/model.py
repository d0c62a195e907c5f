"""The replay model of the servo and the library of candidate effects.

The replay model (``ServoModel``) is the scenario's **LagPlant-equivalent**,
vectorised over joints and run at the servo period ``h``:

- the servo samples its target every ``h`` on the grid ``t_k = t0 + k h``
  (``t0`` = the first command's time) and holds it: ``y[k]`` is the latest
  command sent at or before ``t_k``;
- ``q[k+1] = a q[k] + (1 - a) y[k]``, ``a = exp(-h / tau)`` -- the MPC's and
  ``rtvla.systems.plant.lag_plant.LagPlant``'s model, with LagPlant's convention
  that the value computed at ``t_k`` holds on ``(t_k, t_{k+1}]``
  (checked bit for bit against LagPlant in ``tests/test_gap_model.py``);
- a reading stamped ``t`` holds ``q(t - t_proprio)``, as
  ``rtvla.systems.sensing.proprio_sensor.ProprioSensor``.

It is *not* the MultibodyPlant ``ArmPlant``: the gap is measured against the
first-order lag the controller assumes. The same effects run in the Drake
plant path as ``rtvla.systems.plant.servo_effects.ServoEffects`` (a scenario's
``plant.effects``), checked against this replay per effect in
``tests/test_servo_effects.py``; both take the effects' arithmetic from
``rtvla.models.servo.effects`` (this module adds what fitting needs: bounds,
initial guesses, search grids, the per-log replay).

Effects
-------
Each effect is a small class: a name, parameters (``Param``: name, unit,
bounds, initial guess) given per joint, the stage of the model it changes,
and a docstring saying what physical cause it models. The stages run in this
order: servo *dynamics* (on the grid) -> *output* (the measured link side,
on the grid) -> *reading* (at each reading's stamp); the *camera* stage
(``camera_offset``) acts on the camera frames' link positions only. Effects
compose: a model holds any set of them, at most one of each. Known
approximation: ``gravity_sag`` takes the gravity load on the nominal grid
(computed once per log), the Drake system at the plant's position; they
differ only when a dynamics effect is present too (second order in both).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np


def _default_numba_cache_dir() -> str | None:
    """Where numba keeps rtvla's compiled kernels unless told otherwise.

    numba's default is a ``__pycache__`` beside the source, i.e. inside
    site-packages for a regular install. pip does not know those files, so
    ``pip uninstall rtvla`` leaves ``site-packages/rtvla/...`` behind, and
    that leftover folder is then imported as a namespace package ahead of a
    later ``pip install -e .`` (``import rtvla`` finds no CLI). The user's
    cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``) has no such trap.
    None if that folder cannot be made or written (numba's default then)."""
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        path = base / "rtvla" / "numba"
        path.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):  # RuntimeError: no home folder
        return None
    return str(path) if os.access(path, os.W_OK) else None


# numba reads NUMBA_CACHE_DIR once, when it is imported; so this applies only
# if nothing imported numba before, and never overrides a folder the user
# chose. It is process-wide: other numba code of the process caches there too.
if "numba" not in sys.modules and "NUMBA_CACHE_DIR" not in os.environ:
    _cache_dir = _default_numba_cache_dir()
    if _cache_dir:
        os.environ["NUMBA_CACHE_DIR"] = _cache_dir

from numba import njit  # noqa: E402  (after the cache folder is chosen)
from scipy.signal import lfilter, ss2tf  # noqa: E402

from rtvla.models.servo.effects import Dynamics, per_joint, quantise, split_delay  # noqa: E402
from rtvla.models.servo.lag import DEFAULT_TAU, pole  # noqa: E402


@dataclass(frozen=True)
class Param:
    """One parameter of an effect (given per joint).

    Attributes:
        name: its name; unit: its unit; lower, upper: bounds for fitting;
        init: initial guess; fmt_scale, fmt_unit: how the report prints it.
    """

    name: str
    unit: str
    lower: float
    upper: float
    init: float
    fmt_scale: float = 1.0
    fmt_unit: str = ""
    starts: tuple = ()  # extra starting points for the fit (a saturation at init may be inactive)
    polish: bool = False  # refined by a local search after the fit (a threshold with no useful gradient)
    # (lower, upper) refitted with when a fit ends at a bound that is only a
    # search convenience; a side equal to the bound above is physics. () : both are.
    widen: tuple = ()


class Effect:
    """A named, parameterised addition to the replay model (see module doc)."""

    name: str = ""
    stage: str = "dynamics"  # dynamics | output | reading | camera
    params: tuple = ()
    smooth: bool = True  # False: left out while other parameters are fitted (non-differentiable)
    needs_gravity: bool = False
    needs_camera: bool = False
    shared: bool = False  # True: one value for all joints (a property of one device)
    # A grid of parameter values searched before the least-squares fit (its
    # best point per joint is the fit's start): saturations, deadbands and
    # delays have no gradient where they are inactive, so a single start
    # often never reaches them. ``grid_relative``: param -> the param it is a
    # fraction of.
    grid: dict = {}
    grid_relative: dict = {}

    @classmethod
    def describe(cls) -> str:
        return " ".join((cls.__doc__ or "").split())

    def fit_direct(self, data, model) -> Optional[dict]:
        """Effects that are not fitted by least squares estimate their parameters here."""
        return None

    def start_values(self, data, model) -> list:
        """Direct estimates of the parameters (dicts of per-joint values), tried
        as starting points of the least-squares fit besides ``Param.init``."""
        return []


class DeadTime(Effect):
    """Dead time: an extra pure delay between command and reading (transport
    delay in the servo, a longer reading delay than t_proprio, a bus that
    buffers one more frame). Applied at the reading side, which for a
    time-invariant servo is the same as delaying the command. d < 0 means
    the scenario's t_proprio is too long."""

    name = "dead_time"
    stage = "reading"
    params = (Param("d", "s", -0.04, 0.1, 0.0, 1e3, "ms", widen=(-0.2, 0.3)),)
    grid = {"d": np.linspace(-0.04, 0.1, 36)}


class LagTau(Effect):
    """A different lag time constant: the servo's first-order lag is slower or
    faster than the scenario's tau (gains retuned, load inertia, a firmware
    filter)."""

    name = "lag_tau"
    stage = "dynamics"
    params = (Param("tau", "s", 0.02, 0.6, DEFAULT_TAU, 1e3, "ms", widen=(0.004, 3.0)),)
    grid = {"tau": np.geomspace(0.03, 0.5, 12)}


class SecondOrder(Effect):
    """An under-damped second-order servo, ``q'' = wn^2 (y - q) - 2 zeta wn q'``,
    instead of the first-order lag (a stiff PD on a light load, an
    elastic gearbox): overshoot and ringing after fast moves."""

    name = "second_order"
    stage = "dynamics"
    params = (Param("wn", "rad/s", 2.0, 60.0, 12.0, starts=(25.0,), widen=(0.5, 300.0)),
              Param("zeta", "-", 0.05, 1.5, 0.7, starts=(0.3,), widen=(0.01, 6.0)))
    grid = {"wn": np.geomspace(4.0, 50.0, 7), "zeta": np.array([0.15, 0.3, 0.5, 0.8, 1.2])}


class VelocitySaturation(Effect):
    """Velocity saturation: the joint cannot move faster than ``vmax`` (the
    drive's speed limit, back-EMF at the supply voltage)."""

    name = "velocity_saturation"
    stage = "dynamics"
    params = (Param("vmax", "rad/s", 0.05, 6.0, 2.0, starts=(1.0, 0.5), polish=True, widen=(0.01, 30.0)),)
    grid = {"vmax": np.geomspace(0.1, 5.0, 30)}  # fine: the fit in the limit is jagged


class AccelerationSaturation(Effect):
    """Acceleration (torque) saturation: the joint's velocity cannot change
    faster than ``amax`` (the motor's peak torque over the reflected inertia;
    torque saturation of a position servo shows as this)."""

    name = "acceleration_saturation"
    stage = "dynamics"
    params = (Param("amax", "rad/s^2", 0.5, 80.0, 20.0, starts=(8.0, 3.0), polish=True,
                    widen=(0.1, 400.0)),)
    grid = {"amax": np.geomspace(0.8, 60.0, 40)}  # fine: the fit in the limit is jagged


class CoulombFriction(Effect):
    """Coulomb friction: a constant friction torque ``F`` that the servo's
    proportional action must overcome, i.e. a deadband ``e_c = F / Kp`` on the
    tracking error (the joint stops short of its target, an offset of
    ``e_c`` against the direction of motion)."""

    name = "coulomb_friction"
    stage = "dynamics"
    params = (Param("e_c", "rad", 0.0, 0.05, 0.002, 1e3, "mrad", widen=(0.0, 0.2)),)
    grid = {"e_c": np.geomspace(0.0005, 0.04, 12)}


class Stiction(Effect):
    """Stiction: static friction above Coulomb friction. A stuck joint starts
    only when its tracking error exceeds the breakaway ``e_s``; moving, it
    sees the Coulomb deadband ``e_c`` (<= e_s) and sticks again when it stops."""

    name = "stiction"
    stage = "dynamics"
    params = (Param("e_s", "rad", 0.0, 0.05, 0.004, 1e3, "mrad", polish=True, widen=(0.0, 0.2)),
              Param("e_c", "rad", 0.0, 0.05, 0.001, 1e3, "mrad", widen=(0.0, 0.2)))
    # e_c as a fraction of e_s on the grid (e_c <= e_s)
    grid = {"e_s": np.geomspace(0.001, 0.04, 10), "e_c": np.array([0.0, 0.2, 0.4, 0.7])}
    grid_relative = {"e_c": "e_s"}


class Backlash(Effect):
    """Backlash: play of total width ``b`` in the gearbox between the servoed
    motor and the measured link; the link stays put after a reversal until
    the motor has crossed the gap."""

    name = "backlash"
    stage = "output"
    params = (Param("b", "rad", 0.0, 0.05, 0.003, 1e3, "mrad", widen=(0.0, 0.2)),)
    grid = {"b": np.geomspace(0.0005, 0.04, 12)}


class GravitySag(Effect):
    """Gravity sag: the link deflects under its gravity load ``g(q)`` by a
    compliance ``c`` (rad/(N m)) that the servo does not correct (imperfect
    gravity feed-forward, elastic joint). Needs the arm model (6 joints)."""

    name = "gravity_sag"
    stage = "output"
    needs_gravity = True
    params = (Param("c", "rad/(N m)", -0.01, 0.01, 0.0, 1e3, "mrad/(N m)", widen=(-0.05, 0.05)),)


class Quantisation(Effect):
    """Encoder quantisation: readings are multiples of a step ``delta`` (a
    coarse encoder, a driver that truncates). Estimated from the lattice the
    readings lie on, not by least squares. The position the encoder sees
    jitters by ``dither`` (rad, standard deviation: vibration, sensor noise
    before the rounding), so which of two steps a reading near a boundary
    falls on is random; the replay predicts the expected reading (a smoothed
    staircase), the best prediction there is. The simulation rounds
    (``ServoEffects``); the dither is a property of the measurement and is
    not written into a scenario."""

    name = "quantisation"
    stage = "reading"
    smooth = False
    params = (Param("delta", "rad", 0.0, 0.05, 0.0, 1e3, "mrad"),
              Param("dither", "rad", 0.0, 0.05, 0.0, 1e3, "mrad"))
    DITHER = (0.0, 0.03, 0.06, 0.1, 0.14, 0.2, 0.28, 0.4, 0.6, 1.0)  # fractions of delta searched

    def fit_direct(self, data, model) -> Optional[dict]:
        deltas = np.array([lattice_step(r) for r in data.reported])
        pred = predict_readings(model, data, skip=("quantisation",))
        train = [~data.is_test(t) for t in data.t_reported]
        dither = np.zeros(deltas.size)
        for j, (r, p, m) in enumerate(zip(data.reported, pred, train)):
            if deltas[j] <= 0:
                continue
            errs = [np.sum((r[m] - quantise(p[m], deltas[j], f * deltas[j])) ** 2) for f in self.DITHER]
            dither[j] = self.DITHER[int(np.argmin(errs))] * deltas[j]
        return {"delta": deltas, "dither": dither}


def lattice_step(x, tol: float = 0.02) -> float:
    """The step ``delta`` of a lattice that ``x`` lies on (>= 85 % of samples
    within ``tol * delta`` of a multiple), or 0 if there is none."""
    x = np.asarray(x, dtype=float)
    d = np.abs(np.diff(x))
    d = d[d > 1e-9]
    if d.size < 10:
        return 0.0
    for cand in np.unique(np.round(np.sort(d)[: max(5, d.size // 50)], 9)):
        if cand <= 0:
            continue
        frac = np.abs(x / cand - np.round(x / cand))
        if np.mean(frac < tol) >= 0.85:
            return float(cand)
        break
    return 0.0


class CameraOffset(Effect):
    """Camera timestamp offset: the camera's frames were exposed ``o`` earlier
    than their stamps say under the scenario's t_camera (a camera clock offset
    from the host's, a driver that stamps on arrival, a wrong t_camera). One
    value for the camera, not per joint; needs camera frames in the log. In a
    scenario it is a correction of ``delays.t_camera`` (+ o)."""

    name = "camera_offset"
    stage = "camera"
    shared = True
    needs_camera = True
    params = (Param("o", "s", -0.1, 0.1, 0.0, 1e3, "ms", widen=(-0.3, 0.3)),)
    grid = {"o": np.linspace(-0.1, 0.1, 41)}


EFFECTS = {e.name: e for e in (DeadTime, LagTau, SecondOrder, VelocitySaturation, AccelerationSaturation,
                               CoulombFriction, Stiction, Backlash, GravitySag, Quantisation, CameraOffset)}


# ------------------------------------------------------------------ the model

@dataclass
class ServoModel:
    """The replay model: the scenario's LagPlant-equivalent plus effects.

    Args:
        tau: lag time constant (s); period: servo period h (s);
        t_proprio: reading delay (s); effects: name -> {param: (n,) values}.
    """

    tau: float
    period: float
    t_proprio: float
    effects: dict = field(default_factory=dict)

    def with_effect(self, name: str, values: dict) -> "ServoModel":
        eff = dict(self.effects)
        eff[name] = {k: np.asarray(v, dtype=float) for k, v in values.items()}
        return ServoModel(self.tau, self.period, self.t_proprio, eff)

    @property
    def names(self) -> list:
        return list(self.effects)


def command_grid(t_cmd, y_cmd, t0: float, period: float, num_steps: int) -> np.ndarray:
    """``y[k]``: the latest command sent at or before ``t_k = t0 + k h``
    (before the first command: the first command)."""
    tk = t0 + period * np.arange(num_steps)
    i = np.searchsorted(np.asarray(t_cmd), tk + 1e-9, side="right") - 1
    return np.asarray(y_cmd)[np.clip(i, 0, None)]


# The per-step loops of ``simulate_grid``, compiled with numba: the fits
# replay a log ~1000 times, and as numpy loops over ~2000 steps these were
# ~90 % of the workflow's time (each np.clip of a 6-vector costs ~6 us). The
# arithmetic is the numpy version's, element by element and in the same
# order (numba contracts nothing into FMAs without fastmath), so results are
# bit-equal; ``tests/test_gap_model.py`` checks LagPlant bit for bit. Their
# numbers come from ``rtvla.models.servo.effects.Dynamics``, their arithmetic
# is ``dynamics_step``'s (the Drake plant path's), one joint at a time.
@njit(cache=True)
def _lag_steps(y, q0, a, b, out):  # q[k+1] = a q[k] + b y[k]
    K, n = y.shape
    q = q0.copy()
    out[0] = q
    for k in range(K):
        for j in range(n):
            q[j] = a[j] * q[j] + b[j] * y[k, j]
            out[k + 1, j] = q[j]


@njit(cache=True)
def _clip(x, lo, hi):  # np.clip's order: max with lo, then min with hi
    return min(max(x, lo), hi)


@njit(cache=True)
def _servo_steps(y, q0, b, h, use_so, a00, a01, a10, a11, b0, b1, use_st, e_s, e_c_st, use_cf, e_c,
                 use_vs, dq_max, use_as, ddq_max, out):
    K, n = y.shape
    q = q0.copy()
    v = np.zeros(n)
    dq_prev = np.zeros(n)
    stuck = np.zeros(n, dtype=np.bool_)
    out[0] = q
    for k in range(K):
        for j in range(n):
            if use_so:
                qn = a00[j] * q[j] + a01[j] * v[j] + b0[j] * y[k, j]
                v[j] = a10[j] * q[j] + a11[j] * v[j] + b1[j] * y[k, j]
                dq = qn - q[j]
            else:
                e = y[k, j] - q[j]
                if use_st:
                    ae = abs(e)
                    stuck_j = stuck[j] and not ae > e_s[j]  # a stuck joint breaks away above e_s
                    eff = np.sign(e) * max(ae - e_c_st[j], 0.0)
                    if stuck_j:
                        eff = 0.0
                    stuck[j] = stuck_j or eff == 0.0
                    e = eff
                elif use_cf:
                    e = np.sign(e) * max(abs(e) - e_c[j], 0.0)
                dq = b[j] * e
            raw = dq
            if use_as:
                dq = _clip(dq, dq_prev[j] - ddq_max[j], dq_prev[j] + ddq_max[j])
            if use_vs:
                dq = _clip(dq, -dq_max[j], dq_max[j])
            if use_so and (use_as or use_vs) and dq != raw:
                v[j] = dq / h  # a clipped step leaves at its mean velocity
            dq_prev[j] = dq
            q[j] = q[j] + dq
            out[k + 1, j] = q[j]


@njit(cache=True)
def _backlash(out, half):  # the link follows the motor within +- half the gap
    K1, n = out.shape
    x = out[0].copy()
    for k in range(K1):
        for j in range(n):
            x[j] = _clip(x[j], out[k, j] - half[j], out[k, j] + half[j])
            out[k, j] = x[j]


def simulate_grid(model: ServoModel, y: np.ndarray, q0: np.ndarray, skip=()) -> np.ndarray:
    """Grid values ``q[0..K]`` (``(K+1, n)``) of the servoed joint (dynamics
    and output stages) for held targets ``y`` (``(K, n)``). ``q[k]`` holds on
    ``(t_{k-1}, t_k]``. Effects named in ``skip`` are left out."""
    eff = {k: v for k, v in model.effects.items() if k not in skip}
    h = model.period
    y = np.ascontiguousarray(y, dtype=float)
    K, n = y.shape
    q = np.array(q0, dtype=float)
    out = np.empty((K + 1, n))
    out[0] = q
    d = Dynamics.of(eff, n, model.tau, h)
    if d.second_order is not None and not d.saturated:
        # Linear second order: a filter per joint on the deviation from the rest pose.
        for j in range(n):
            num, den = ss2tf(d.Ad[j], d.Bd[j][:, None], np.array([[1.0, 0.0]]), np.zeros((1, 1)))
            u = np.append(y[:, j], y[-1, j]) - q[j] if K else np.zeros(1)
            out[:, j] = q[j] + lfilter(num[0], den, u)  # output k = q[k]: no feedthrough
    elif d.linear:
        a, b = d.a, d.b
        if "lag_tau" not in eff:  # the nominal lag, in LagPlant's own (scalar) arithmetic: bit-equal
            a = np.full(n, pole(h, model.tau))
            b = 1.0 - a
        _lag_steps(y, q, per_joint(a, n), per_joint(b, n), out)
    else:
        zero = np.zeros(n)
        opt = lambda x: zero if x is None else x  # noqa: E731  (numba wants an array for an absent effect)
        _servo_steps(y, q, d.b, h, d.second_order is not None, *(d.second_order or (zero,) * 6),
                     d.e_s is not None, opt(d.e_s), opt(d.e_c_stiction), d.e_c is not None, opt(d.e_c),
                     d.dq_max is not None, opt(d.dq_max), d.ddq_max is not None, opt(d.ddq_max), out)
    bl = eff.get("backlash")
    if bl is not None:
        _backlash(out, per_joint(0.5 * bl["b"], n))
    return out


# read_grid's indices per (stamps, delay, grid): the fits replay a log ~1000
# times with the same stamps, and the indices cost more than the replay. The
# entry holds its stamps array, so an id is not reused while it is cached.
_READ_INDEX: dict = {}


def read_grid(grid: np.ndarray, t0: float, period: float, stamps, delay, extra: float = 0.0) -> np.ndarray:
    """The piecewise-constant grid value seen at ``stamps - delay`` (one joint:
    ``grid`` (K+1,)): ``q(t) = q[ceil((t - t0) / h)]``, the rest pose before
    t0 (ProprioSensor's convention). An ``extra`` delay (a dead time) that is
    not a multiple of h blends the two neighbouring whole-step extra delays
    linearly (a fractional delay, smooth in ``extra``); ``extra = 0`` is exact."""
    stamps = np.asarray(stamps, dtype=float)
    K = grid.shape[0] - 1
    m, f = split_delay(extra, period)
    m, f = int(m), float(f)

    def at(shift_steps):
        key = (id(stamps), stamps.size, float(delay), float(t0), float(period), int(shift_steps), K)
        hit = _READ_INDEX.get(key)
        if hit is None:
            s = (stamps - delay - t0) / period - shift_steps
            hit = (stamps, np.clip(np.ceil(s - 1e-9).astype(int), 0, K))
            if len(_READ_INDEX) >= 512:
                _READ_INDEX.clear()
            _READ_INDEX[key] = hit
        return grid[hit[1]]

    if f == 0.0:
        return at(m)
    return (1 - f) * at(m) + f * at(m + 1)


def link_grid(model: ServoModel, data, grid=None, skip=()) -> np.ndarray:
    """The link side on the grid: dynamics and output stages (gravity sag included)."""
    eff = {k: v for k, v in model.effects.items() if k not in skip}
    if grid is None:
        grid = simulate_grid(model, data.y_grid, data.q0, skip=skip)
    if "gravity_sag" in eff and data.gravity is not None:
        grid = grid + eff["gravity_sag"]["c"][None, :] * data.gravity
    return grid


def predict_camera(model: ServoModel, data, grid) -> list:
    """Predicted camera positions per joint at the frames' stamps: the link
    side (``grid`` from ``link_grid``) at ``stamp - t_camera - o`` (linear
    between grid values), the rest pose before t0. Reading-stage effects (dead time, quantisation) do not
    reach the camera."""
    o = float(np.ravel(model.effects["camera_offset"]["o"])[0]) if "camera_offset" in model.effects else 0.0
    # The whole delay as a fractional one (blended), so that t_camera + o is
    # one number: the same prediction as a scenario whose t_camera is corrected.
    return [read_grid(grid[:, j], data.t0, model.period, data.t_camera[j], 0.0, data.camera_delay + o)
            for j in range(data.num_joints)]


def predict_readings(model: ServoModel, data, grid=None, skip=()) -> list:
    """Predicted readings per joint at the measured stamps (a list of arrays)."""
    eff = {k: v for k, v in model.effects.items() if k not in skip}
    grid = link_grid(model, data, grid, skip)
    out = []
    for j in range(data.num_joints):
        d = eff["dead_time"]["d"][j] if "dead_time" in eff else 0.0
        r = read_grid(grid[:, j], data.t0, model.period, data.t_reported[j], model.t_proprio, d)
        if "quantisation" in eff:
            q = eff["quantisation"]
            r = quantise(r, q["delta"][j], q["dither"][j] if "dither" in q else 0.0)
        out.append(r)
    return out
