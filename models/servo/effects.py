r"""The servo effects: what a real position servo adds to the first-order lag.

The effects ``rtvla gap`` fits and a scenario's ``plant.effects`` adds to the
simulated plant. Both the gap replay (``rtvla.analysis.gap.model``, numba
kernels over a whole log) and the Drake plant path
(``rtvla.systems.plant.servo_effects.ServoEffects``, one step at a time)
take the effects' parameters, checks and arithmetic from here.

Each effect acts in one stage, in this order:

- *dynamics* (``lag_tau``, ``second_order``, ``velocity_saturation``,
  ``acceleration_saturation``, ``coulomb_friction``, ``stiction``): the
  servo's step ``dq`` per servo period h (``Dynamics``, ``dynamics_step``).
  Without ``second_order`` the step is ``b e`` with ``b = 1 - exp(-h / tau)``
  (``tau`` of ``lag_tau``, else the nominal one) and ``e`` the tracking
  error less the friction deadband (``stiction``: a stuck joint starts only
  above the breakaway ``e_s``); ``second_order`` is the zero-order-hold
  discretisation of ``q'' = wn^2 (y - q) - 2 zeta wn q'``
  (``second_order_matrices``). The step is then clipped to ``dq_prev +-
  amax h^2`` and to ``+- vmax h``; a clipped second-order step leaves at its
  mean velocity.
- *output* (``backlash``, ``gravity_sag``): the measured link side:
  backlash of total width b (the link stays put until the motor crosses the
  play, ``backlash``), then ``+ c g(q)`` with the gravity torques ``g``.
- *reading* (``dead_time``, ``quantisation``): only what the encoder reads:
  the link delayed by ``d`` (a fractional delay blends the two neighbouring
  whole-step delays linearly, ``split_delay``) and rounded to multiples of
  ``delta`` (``quantise``).

Parameters are per joint: ``{name: {param: (n,) values}}`` (``check_effects``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.linalg import expm
from scipy.special import ndtr

from rtvla.models.servo.lag import decay

# Each effect's stage and parameters, in order.
PARAMS = {
    "dead_time": ("reading", ("d",)),
    "lag_tau": ("dynamics", ("tau",)),
    "second_order": ("dynamics", ("wn", "zeta")),
    "velocity_saturation": ("dynamics", ("vmax",)),
    "acceleration_saturation": ("dynamics", ("amax",)),
    "coulomb_friction": ("dynamics", ("e_c",)),
    "stiction": ("dynamics", ("e_s", "e_c")),
    "backlash": ("output", ("b",)),
    "gravity_sag": ("output", ("c",)),
    "quantisation": ("reading", ("delta",)),
}
EXCLUSIVE = [("lag_tau", "second_order"), ("coulomb_friction", "stiction")]
# The parameter of an effect that must be > 0 or >= 0.
_POSITIVE = {"lag_tau": "tau", "second_order": "wn", "velocity_saturation": "vmax",
             "acceleration_saturation": "amax"}
_NONNEGATIVE = {"coulomb_friction": "e_c", "backlash": "b", "quantisation": "delta"}


def _check_values(name: str, values: dict, num_joints: int, where: str) -> dict:
    names = PARAMS[name][1]
    extra = [k for k in values if k not in names]
    missing = [k for k in names if k not in values]
    if extra or missing:
        raise ValueError(f"{where}: effect {name!r} takes the parameters {', '.join(names)}"
                         f"{'; unknown ' + ', '.join(extra) if extra else ''}"
                         f"{'; missing ' + ', '.join(missing) if missing else ''}")
    p = {}
    for k in names:
        v = np.atleast_1d(np.asarray(values[k], dtype=float))
        if v.size == 1:
            v = np.full(num_joints, float(v[0]))
        if v.shape != (num_joints,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{where}: {name}.{k} must be 1 or {num_joints} finite numbers, got {values[k]!r}")
        p[k] = v
    return p


def check_effects(effects: dict, num_joints: int, where: str = "ServoEffects") -> dict:
    """``effects`` as ``{name: {param: (n,) array}}``; a ``ValueError`` naming
    the effect or parameter that cannot be used."""
    out = {}
    for name, values in effects.items():
        if name not in PARAMS:
            raise ValueError(f"{where}: unknown effect {name!r}; the effects are {', '.join(PARAMS)}")
        p = _check_values(name, values, num_joints, where)
        for bounds, ok, text in ((_POSITIVE, lambda v: v > 0, "> 0"), (_NONNEGATIVE, lambda v: v >= 0, ">= 0")):
            k = bounds.get(name)
            if k is not None and not np.all(ok(p[k])):
                raise ValueError(f"{where}: {name}.{k} out of range (must be {text}), got {p[k].tolist()}")
        if name == "second_order" and not np.all(p["zeta"] > 0):
            raise ValueError(f"{where}: second_order.zeta must be > 0, got {p['zeta'].tolist()}")
        if name == "stiction" and not (np.all(p["e_s"] >= 0) and np.all(p["e_c"] >= 0)):
            raise ValueError(f"{where}: stiction.e_s and e_c must be >= 0, got {p['e_s'].tolist()}, {p['e_c'].tolist()}")
        out[name] = p
    for a, b in EXCLUSIVE:
        if a in out and b in out:
            raise ValueError(f"{where}: {a} and {b} are alternatives; give one of them")
    return out


def has_dynamics(effects: dict) -> bool:
    """True if any effect of ``effects`` changes the servo's dynamics."""
    return any(PARAMS[k][0] == "dynamics" for k in effects if k in PARAMS)


def reading_shift(effects: dict, period: float) -> float:
    """Whole servo periods (s) to take off the sensor's t_proprio so that every
    joint's dead time is a causal delay (0 without a negative dead time)."""
    d = effects.get("dead_time", {}).get("d")
    if d is None:
        return 0.0
    worst = -float(np.min(np.asarray(d, dtype=float)))
    return period * math.ceil(worst / period - 1e-9) if worst > 0 else 0.0


def per_joint(v, n: int) -> np.ndarray:
    """A parameter as an (n,) contiguous float array (a value shared by the
    joints may be given as a scalar)."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=float), (n,)))


# ------------------------------------------------------------------ dynamics

def second_order_matrices(wn, zeta, h) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad (n, 2, 2), Bd (n, 2))``: the zero-order-hold discretisation at
    step ``h`` of ``q'' = wn^2 (y - q) - 2 zeta wn q'``, state ``[q, q']``,
    per joint, in one batched ``expm`` (bit-equal to one call per joint,
    which cost ~100x more: the fits call this thousands of times)."""
    wn = np.asarray(wn, dtype=float)
    zeta = np.asarray(zeta, dtype=float)
    n = wn.size
    M = np.zeros((n, 3, 3))
    M[:, 0, 1] = h
    M[:, 1, 0] = -wn ** 2 * h
    M[:, 1, 1] = -2 * zeta * wn * h
    M[:, 1, 2] = wn ** 2 * h
    E = expm(M)
    return E[:, :2, :2], E[:, :2, 2]


@dataclass(frozen=True)
class Dynamics:
    """The dynamics stage's per-joint numbers (see the module docstring).

    Attributes (each (n,), or None when the effect is absent):
        period: h (s).
        a: ``exp(-h / tau)``; b: ``1 - a``, the first-order step's gain.
        second_order: ``(a00, a01, a10, a11, b0, b1)``: ``Ad`` and ``Bd``.
        e_s, e_c_stiction: stiction's breakaway and (<= e_s) Coulomb deadband (rad).
        e_c: Coulomb friction's deadband (rad).
        dq_max: ``vmax h`` (rad per step); ddq_max: ``amax h^2``.
        Ad, Bd: the second-order matrices, for a linear filter.
    """

    period: float
    a: np.ndarray
    b: np.ndarray
    second_order: Optional[tuple] = None
    e_s: Optional[np.ndarray] = None
    e_c_stiction: Optional[np.ndarray] = None
    e_c: Optional[np.ndarray] = None
    dq_max: Optional[np.ndarray] = None
    ddq_max: Optional[np.ndarray] = None
    Ad: Optional[np.ndarray] = None
    Bd: Optional[np.ndarray] = None

    @classmethod
    def of(cls, effects: dict, num_joints: int, tau: float, period: float) -> "Dynamics":
        """From ``effects`` (``{name: {param: values}}``; other stages are
        ignored), the nominal lag ``tau`` (s) and the servo period (s)."""
        n, h = num_joints, period
        tau_j = effects["lag_tau"]["tau"] if "lag_tau" in effects else tau
        a = decay(h, per_joint(tau_j, n))
        out = dict(period=h, a=a, b=1.0 - a)
        so = effects.get("second_order")
        if so is not None:
            Ad, Bd = second_order_matrices(per_joint(so["wn"], n), per_joint(so["zeta"], n), h)
            out.update(Ad=Ad, Bd=Bd, second_order=tuple(np.ascontiguousarray(x) for x in (
                Ad[:, 0, 0], Ad[:, 0, 1], Ad[:, 1, 0], Ad[:, 1, 1], Bd[:, 0], Bd[:, 1])))
        st = effects.get("stiction")
        if st is not None:
            out.update(e_s=per_joint(st["e_s"], n), e_c_stiction=per_joint(np.minimum(st["e_c"], st["e_s"]), n))
        if "coulomb_friction" in effects:
            out["e_c"] = per_joint(effects["coulomb_friction"]["e_c"], n)
        if "velocity_saturation" in effects:
            out["dq_max"] = per_joint(effects["velocity_saturation"]["vmax"] * h, n)
        if "acceleration_saturation" in effects:
            out["ddq_max"] = per_joint(effects["acceleration_saturation"]["amax"] * h * h, n)
        return cls(**out)

    @property
    def saturated(self) -> bool:
        return self.dq_max is not None or self.ddq_max is not None

    @property
    def linear(self) -> bool:
        """The plain first-order lag or a plain second order: no friction, no saturation."""
        return not self.saturated and self.e_c is None and self.e_s is None


def dynamics_step(d: Dynamics, q, y, v, dq_prev, stuck):
    """One servo step from ``q`` under the held target ``y`` (all (n,)):
    returns ``(dq, v, stuck)``, the step, the second order's velocity and
    stiction's stuck flags after it. (The gap replay's numba kernel runs the
    same arithmetic over a whole log.)"""
    if d.second_order is not None:
        a00, a01, a10, a11, b0, b1 = d.second_order
        qn = a00 * q + a01 * v + b0 * y
        v = a10 * q + a11 * v + b1 * y
        if not d.saturated:
            return qn - q, v, stuck
        dq = qn - q
    else:
        e = y - q
        if d.e_s is not None:
            ae = np.abs(e)
            stuck = stuck & ~(stuck & (ae > d.e_s))  # a stuck joint breaks away above e_s
            eff_e = np.sign(e) * np.maximum(ae - d.e_c_stiction, 0.0)
            eff_e = np.where(stuck, 0.0, eff_e)
            stuck = stuck | (eff_e == 0.0)
            e = eff_e
        elif d.e_c is not None:
            e = np.sign(e) * np.maximum(np.abs(e) - d.e_c, 0.0)
        dq = d.b * e
    raw = dq
    if d.ddq_max is not None:
        dq = np.clip(dq, dq_prev - d.ddq_max, dq_prev + d.ddq_max)
    if d.dq_max is not None:
        dq = np.clip(dq, -d.dq_max, d.dq_max)
    if d.second_order is not None:
        v = np.where(dq != raw, dq / d.period, v)  # a clipped step leaves at its mean velocity
    return dq, v, stuck


# ------------------------------------------------------------------ output and reading

def backlash(q, x_link, width):
    """The link position after the motor moved to ``q``: it stays at ``x_link``
    within the play ``+- width / 2`` (all (n,), rad)."""
    half = 0.5 * width
    return np.clip(x_link, q - half, q + half)


def split_delay(delay, step):
    """``(m, f)``: a delay (s) as ``m`` whole steps plus a fraction ``f`` in
    [0, 1) of one (``f`` below 1e-9 is 0); the reading is then
    ``(1 - f) x[m steps ago] + f x[m + 1 steps ago]``."""
    s = np.asarray(delay, dtype=float) / step
    m = np.floor(s + 1e-9)
    f = s - m
    return m.astype(int), np.where(f < 1e-9, 0.0, f)


def quantise(x, delta, dither: float = 0.0):
    """The reading of position ``x`` by an encoder of step ``delta`` (one, or
    one per entry of ``x``; 0: no rounding): rounded (``dither = 0``), else
    its expected value when the position jitters by ``dither`` (Gaussian,
    rad) before the rounding (the two steps nearest to x and the one beyond;
    dither < delta)."""
    if np.ndim(delta) == 0:
        if delta <= 0:
            return x
        m = np.round(x / delta)
        if dither <= 0:
            return delta * m
        up = ndtr((x - (m + 0.5) * delta) / dither)  # P(reading >= m + 1)
        down = ndtr(((m - 0.5) * delta - x) / dither)  # P(reading <= m - 1)
        return delta * (m + up - down)
    delta = np.asarray(delta, dtype=float)
    return np.where(delta > 0, delta * np.round(x / np.where(delta > 0, delta, 1.0)), x)
