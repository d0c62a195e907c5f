"""What a fitted effect means, in words built from its fitted parameters.

``describe(name, values, nominal)`` says what the effect's fitted values
imply (a second order with zeta > 1 is two real poles, not ringing; a
negative dead time says the scenario's reading delay is too long), per group
of joints in the same regime. ``bound_flags`` lists the parameters that sit
within ``BOUND_TOLERANCE`` of their search bound: such a value is where the
search stopped, not an identification. ``LOOKALIKES`` names the library's
known equivalences (effects that predict nearly the same on many logs).
"""

from __future__ import annotations

import math

import numpy as np

from rtvla.analysis.gap.model import EFFECTS

BOUND_TOLERANCE = 0.01  # a fraction of the search range: within it, a parameter is at its bound
CRITICAL_BAND = 0.02  # |zeta - 1| below this: critically damped


def _vals(values: dict, key: str, n: int) -> np.ndarray:
    return np.broadcast_to(np.ravel(np.asarray(values[key], dtype=float)), (n,)).astype(float)


def _joints(idx) -> str:
    idx = [int(i) for i in idx]
    return ("joint " if len(idx) == 1 else "joints ") + ", ".join(str(i) for i in idx)


def _groups(labels) -> list:
    """[(label, [joints])] in first-seen order."""
    out = {}
    for j, lab in enumerate(labels):
        out.setdefault(lab, []).append(j)
    return list(out.items())


def _range(x, scale: float, unit: str) -> str:
    x = np.asarray(x, dtype=float) * scale
    lo, hi = float(np.min(x)), float(np.max(x))
    text = f"{lo:.3g} {unit}" if math.isclose(lo, hi, rel_tol=0.02, abs_tol=1e-12) else f"{lo:.3g}-{hi:.3g} {unit}"
    return text.rstrip()


def second_order_regime(wn: float, zeta: float) -> str:
    if abs(zeta - 1.0) < CRITICAL_BAND:
        return "critical"
    return "under" if zeta < 1.0 else "over"


def second_order_poles(wn: float, zeta: float) -> tuple[float, float]:
    """The two real poles' rates (1/s), slow then fast, of an over-damped second order (zeta >= 1)."""
    r = math.sqrt(max(zeta * zeta - 1.0, 0.0))
    return wn * (zeta - r), wn * (zeta + r)


def describe(name: str, values: dict, nominal=None) -> str:
    """The fitted effect in words (module docstring); ``nominal``: the
    ``ServoModel`` the gap was measured against (its tau and t_proprio)."""
    n = int(np.size(np.ravel(np.asarray(next(iter(values.values()))))))
    tau0 = getattr(nominal, "tau", None)
    tp0 = getattr(nominal, "t_proprio", None)
    if name == "second_order":
        return _describe_second_order(values, n)
    if name == "dead_time":
        return _describe_dead_time(values, n, tp0)
    if name == "lag_tau":
        return _describe_lag_tau(values, n, tau0)
    if name == "velocity_saturation":
        vmax = _range(_vals(values, "vmax", n), 1, "rad/s")
        return (f"Velocity saturation: the joints cannot move faster than {vmax}"
                " (a drive's speed limit).")
    if name == "acceleration_saturation":
        return (f"Acceleration (torque) saturation: the joints' velocity cannot change faster than "
                f"{_range(_vals(values, 'amax', n), 1, 'rad/s^2')}.")
    if name == "coulomb_friction":
        return (f"Coulomb friction: a deadband of {_range(_vals(values, 'e_c', n), 1e3, 'mrad')} on the tracking "
                "error; the joint stops short of its target, offset against the direction of motion.")
    if name == "stiction":
        return _describe_stiction(values, n)
    if name == "backlash":
        return (f"Backlash: play of {_range(_vals(values, 'b', n), 1e3, 'mrad')} between motor and link; after a "
                "reversal the link waits until the motor has crossed it.")
    if name == "gravity_sag":
        return _describe_gravity_sag(values, n)
    if name == "quantisation":
        return f"Encoder quantisation: the readings are multiples of {_range(_vals(values, 'delta', n), 1e3, 'mrad')}."
    if name == "camera_offset":
        o = float(np.ravel(values["o"])[0])
        when = "earlier" if o >= 0 else "later"
        return (f"Camera timing: the frames were exposed {abs(o) * 1e3:.3g} ms {when} than their stamps say under "
                f"the scenario's t_camera (t_camera {'+' if o >= 0 else '-'} {abs(o) * 1e3:.3g} ms).")
    return EFFECTS[name].describe()


def _describe_second_order(values: dict, n: int) -> str:
    """Per regime (under-, critically, over-damped): what the fitted wn and zeta imply."""
    parts = []
    wn, zeta = _vals(values, "wn", n), _vals(values, "zeta", n)
    for regime, js in _groups([second_order_regime(w, z) for w, z in zip(wn, zeta)]):
        w, z = wn[js], zeta[js]
        if regime == "under":
            over = 100 * np.exp(-math.pi * z / np.sqrt(1 - z ** 2))
            fd = w * np.sqrt(1 - z ** 2) / (2 * math.pi)
            parts.append(f"{_joints(js)}: under-damped (zeta {_range(z, 1, '')}): overshoot of about "
                         f"{_range(over, 1, '%')} and ringing at {_range(fd, 1, 'Hz')} after fast moves")
        elif regime == "critical":
            parts.append(f"{_joints(js)}: critically damped (zeta {_range(z, 1, '')}): no overshoot, a double "
                         f"pole at {_range(w, 1, 'rad/s')} (time constant {_range(1 / w, 1e3, 'ms')})")
        else:
            slow, fast = zip(*(second_order_poles(a, b) for a, b in zip(w, z)))
            slow, fast = np.array(slow), np.array(fast)
            parts.append(f"{_joints(js)}: over-damped (zeta {_range(z, 1, '')}), no overshoot or ringing: two "
                         f"real poles, a lag of {_range(1 / slow, 1e3, 'ms')} plus a faster pole of "
                         f"{_range(1 / fast, 1e3, 'ms')}, close to that lag with a dead time of about the fast "
                         f"pole's time constant ({_range(1 / fast, 1e3, 'ms')})")
    return "A second-order servo instead of the first-order lag: " + "; ".join(parts) + "."


def _describe_dead_time(values: dict, n: int, tp0) -> str:
    """Per sign of the fitted dead time; a negative one blames the scenario's t_proprio (``tp0``)."""
    parts = []
    d = _vals(values, "d", n)
    for sign, js in _groups(["neg" if x < 0 else "pos" if x > 0 else "zero" for x in d]):
        if sign == "pos":
            parts.append(f"{_joints(js)}: the readings lag the replay by {_range(d[js], 1e3, 'ms')} more than "
                         f"the scenario's reading delay (a transport delay, a buffered frame)")
        elif sign == "neg":
            tp = f" ({tp0 * 1e3:.1f} ms)" if tp0 is not None else ""
            parts.append(f"{_joints(js)}: a negative dead time ({_range(d[js], 1e3, 'ms')}): the readings arrive "
                         f"earlier than the scenario says; its reading delay t_proprio{tp} is too long by "
                         f"{_range(-d[js], 1e3, 'ms')}")
        else:
            parts.append(f"{_joints(js)}: no extra delay")
    return "Dead time: " + "; ".join(parts) + "."


def _describe_lag_tau(values: dict, n: int, tau0) -> str:
    """Per joint group: the fitted tau, slower or faster than the scenario's (``tau0``)."""
    parts = []
    tau = _vals(values, "tau", n)
    ref = tau0 if tau0 is not None else math.nan
    for kind, js in _groups(["slower" if t > ref else "faster" for t in tau]):
        parts.append(f"{_joints(js)}: tau = {_range(tau[js], 1e3, 'ms')}, {kind} than the scenario's "
                     + (f"{ref * 1e3:.1f} ms" if tau0 is not None else "tau"))
    return "A different first-order lag: " + "; ".join(parts) + "."


def _describe_stiction(values: dict, n: int) -> str:
    """Per joint group: a real breakaway, or none beyond the Coulomb deadband."""
    parts = []
    es, ec = _vals(values, "e_s", n), np.minimum(_vals(values, "e_c", n), _vals(values, "e_s", n))
    for kind, js in _groups(["none" if s <= 1.1 * c else "break" for s, c in zip(es, ec)]):
        if kind == "break":
            parts.append(f"{_joints(js)}: a stuck joint breaks away at {_range(es[js], 1e3, 'mrad')} of tracking "
                         f"error and moves with a Coulomb deadband of {_range(ec[js], 1e3, 'mrad')}")
        else:
            parts.append(f"{_joints(js)}: no breakaway beyond the Coulomb deadband "
                         f"({_range(ec[js], 1e3, 'mrad')}): on these joints it is Coulomb friction")
    return "Stiction: " + "; ".join(parts) + "."


def _describe_gravity_sag(values: dict, n: int) -> str:
    """Per sign of the fitted compliance: sagging, or rising (feed-forward too strong)."""
    parts = []
    c = _vals(values, "c", n)
    for kind, js in _groups(["sag" if x >= 0 else "over" for x in c]):
        parts.append(f"{_joints(js)}: " + ("the link sags under its gravity load by "
                                            if kind == "sag" else "the link rises against its gravity load by ")
                     + f"{_range(np.abs(c[js]), 1e3, 'mrad/(N m)')}"
                     + (" (gravity feed-forward too strong)" if kind == "over" else ""))
    return "Gravity sag: " + "; ".join(parts) + "."


def bound_flags(name: str, values: dict, bounds=None) -> list:
    """``[(param, side, joints, bound)]`` for each parameter within
    ``BOUND_TOLERANCE`` of a search bound (``bounds``: (effect, param) ->
    (lower, upper) the fit used, default the ``Param``'s)."""
    eff = EFFECTS[name]
    out = []
    if not eff.smooth:  # estimated directly, not searched between bounds
        return out
    n = int(np.size(np.ravel(np.asarray(values[eff.params[0].name]))))
    for p in eff.params:
        lo, hi = (bounds or {}).get((name, p.name), (p.lower, p.upper))
        v = _vals(values, p.name, n)[:1] if eff.shared else _vals(values, p.name, n)
        tol = BOUND_TOLERANCE * (hi - lo)
        for side, bound, hit in (("lower", lo, v <= lo + tol), ("upper", hi, v >= hi - tol)):
            if np.any(hit):
                out.append((p.name, side, [int(j) for j in np.flatnonzero(hit)], float(bound)))
    return out


def flag_text(name: str, flags: list) -> str:
    eff = EFFECTS[name]
    parts = []
    for pname, side, js, bound in flags:
        p = next(q for q in eff.params if q.name == pname)
        where = "" if eff.shared else f" on {_joints(js)}"
        absent = " (the effect is absent there)" if side == "lower" and bound == 0.0 else ""
        parts.append(f"{pname} at its {side} bound ({bound * p.fmt_scale:.3g} {p.fmt_unit or p.unit}){where}"
                     f"{absent}: not an identification")
    return "; ".join(parts)


# Known equivalences: pairs of effects that predict nearly the same on many logs, and why.
LOOKALIKES = {
    frozenset({"dead_time", "second_order"}): "dead time vs a fast extra pole: an over-damped second order is a lag "
                                              "plus a fast pole, which delays like a dead time of about the fast "
                                              "pole's time constant",
    frozenset({"lag_tau", "dead_time"}): "lag time constant vs dead time: on slow moves a lag longer by dtau delays "
                                         "the response like a dead time of about dtau",
    frozenset({"coulomb_friction", "stiction"}): "Coulomb friction vs stiction: stiction without a breakaway above "
                                                 "its Coulomb deadband is Coulomb friction",
    frozenset({"lag_tau", "second_order"}): "lag vs second order: an over-damped second order with one dominant "
                                            "pole is a first-order lag",
}


def equivalences(a, b) -> list:
    """The known equivalences between two sets of effects: those of the pairs
    one set has and the other lacks (each from a different side)."""
    only_a, only_b = set(a) - set(b), set(b) - set(a)
    return [text for pair, text in LOOKALIKES.items()
            if any(x in only_a and y in only_b or y in only_a and x in only_b for x, y in [tuple(pair)])]
