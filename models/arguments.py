"""Argument checks shared by constructors across rtvla (systems and models).

One place for the checks that were written out inline in each constructor,
so that every one of them also says what is wrong with a NaN, an infinity, a
bool or a string (``int(nan)`` raises "cannot convert float NaN to integer",
which names no argument).
"""

from __future__ import annotations

import math
import numbers


def whole_number(value, what: str, minimum: int, unit: str = "") -> int:
    """``value`` as an int, or a ``ValueError`` saying ``what`` must be an
    integer >= ``minimum`` (``unit`` is appended to the bound, e.g. "ticks").
    Integral floats (5.0) and numpy integers are accepted; bools are not."""
    ok = (isinstance(value, numbers.Real) and not isinstance(value, bool)
          and math.isfinite(value) and float(value).is_integer() and value >= minimum)
    if not ok:
        raise ValueError(f"{what} must be an integer >= {minimum}{' ' + unit if unit else ''}, got {value!r}")
    return int(value)


def positive_finite(value, what: str, unit: str = "s") -> float:
    """``value`` as a float, or a ``ValueError`` saying ``what`` must be a
    finite number > 0 (in ``unit``)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    if not ok:
        raise ValueError(f"{what} must be a finite number > 0{' ' + unit if unit else ''}, got {value!r}")
    return float(value)


def nonnegative_finite(value, what: str, unit: str = "s") -> float:
    """``value`` as a float, or a ``ValueError`` saying ``what`` must be a
    finite number >= 0 (in ``unit``)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value) and value >= 0
    if not ok:
        raise ValueError(f"{what} must be a finite number >= 0{' ' + unit if unit else ''}, got {value!r}")
    return float(value)


def one_of(value, what: str, options):
    """``value``, or a ``ValueError`` saying ``what`` must be one of ``options``."""
    if value not in options:
        raise ValueError(f"{what} must be one of {options!r}, got {value!r}")
    return value


def item_list(text, what: str) -> list:
    """The comma-separated items of ``text``; an empty list or an empty item
    ("1,,2": a typo, not a value to drop) is a ``ValueError`` naming ``what``."""
    items = [t.strip() for t in str(text).split(",")]
    if not any(items):
        raise ValueError(f"{what} has no values: {text!r}")
    if not all(items):
        raise ValueError(f"{what}: an empty item in {text!r}")
    return items


def seed_list(text, what: str = "--seeds") -> list:
    """Seeds from ``text``: comma-separated integers and ranges ``A-B``
    (inclusive); a seed given twice (it would count twice) is a ``ValueError``."""
    out = []
    for item in item_list(text, what):
        first, dash, last = item.partition("-")
        try:
            seeds = range(int(first), int(last) + 1) if dash and first else [int(item)]
        except ValueError:
            raise ValueError(f"{what}: {item!r} is not an integer or a range A-B") from None
        if dash and first and not seeds:
            raise ValueError(f"{what}: the range {item!r} is empty (A-B needs A <= B)")
        for seed in seeds:
            if seed in out:  # the same episode twice would count twice
                raise ValueError(f"{what}: seed {seed} is given twice in {text!r}")
            out.append(seed)
    return out
