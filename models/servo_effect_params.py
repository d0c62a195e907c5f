"""The servo effects' parameters: which each effect takes, where it acts, and
the check of a set of them.

``rtvla.systems.plant.servo_effects.ServoEffects`` runs them in the plant
path; the scenario (``plant.effects``) is checked with the same
``check_effects`` before the run.
"""

from __future__ import annotations

import math

import numpy as np

# Each effect's parameters, in order; its stage. (The replay's EFFECTS hold the
# bounds, units and docs; this is what the system needs to run them.)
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


def check_effects(effects: dict, num_joints: int, where: str = "ServoEffects") -> dict:
    """``effects`` as ``{name: {param: (n,) array}}``; a ``ValueError`` naming
    the effect or parameter that cannot be used."""
    out = {}
    for name, values in effects.items():
        if name not in PARAMS:
            raise ValueError(f"{where}: unknown effect {name!r}; the effects are {', '.join(PARAMS)}")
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
        bad = {"lag_tau": ("tau", lambda v: v > 0), "second_order": ("wn", lambda v: v > 0),
               "velocity_saturation": ("vmax", lambda v: v > 0), "acceleration_saturation": ("amax", lambda v: v > 0),
               "coulomb_friction": ("e_c", lambda v: v >= 0), "backlash": ("b", lambda v: v >= 0),
               "quantisation": ("delta", lambda v: v >= 0)}.get(name)
        if bad and not np.all(bad[1](p[bad[0]])):
            raise ValueError(f"{where}: {name}.{bad[0]} out of range (must be {'>= 0' if name in ('coulomb_friction', 'backlash', 'quantisation') else '> 0'}), got {p[bad[0]].tolist()}")
        if name == "second_order" and not np.all(p["zeta"] > 0):
            raise ValueError(f"{where}: second_order.zeta must be > 0, got {p['zeta'].tolist()}")
        if name == "stiction" and not (np.all(p["e_s"] >= 0) and np.all(p["e_c"] >= 0)):
            raise ValueError(f"{where}: stiction.e_s and e_c must be >= 0, got {p['e_s'].tolist()}, {p['e_c'].tolist()}")
        out[name] = p
    for a, b in EXCLUSIVE:
        if a in out and b in out:
            raise ValueError(f"{where}: {a} and {b} are alternatives; give one of them")
    return out


def reading_shift(effects: dict, period: float) -> float:
    """Whole servo periods (s) to take off the sensor's t_proprio so that every
    joint's dead time is a causal delay (0 without a negative dead time)."""
    d = effects.get("dead_time", {}).get("d")
    if d is None:
        return 0.0
    worst = -float(np.min(np.asarray(d, dtype=float)))
    return period * math.ceil(worst / period - 1e-9) if worst > 0 else 0.0
