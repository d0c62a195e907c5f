"""The calibrated delays as a YAML scenario override.

The file holds only scenario fields (``rtvla.diagrams.scenario``)::

    # rtvla calibrate: uncertainties are standard errors (one sigma)
    delays:
      t_camera: 0.055142  # +- 0.000017 s, n = 587, led
      t_readout: 0.033753  # +- 0.000020 s, n = 587, led
      t_proprio: 0.047348  # +- 0.000038 s, n = 958, sway
    plant:
      tau: 0.143641  # +- 0.000045 s, n = 958, sway
    # not a scenario field: screen_latency = 0.033830 +- 0.000001 s (sway film)

so that ``rtvla simulate --scenario NAME --set "$(cat delays.yaml)"`` runs
with them; uncertainties and anything that is not a scenario field are YAML
comments, and so are the warnings of the calibration that wrote an entry
(``# warning (led): ...``: they travel with the numbers). A measured lag
``tau`` sets ``plant.tau``: the simulated arm lags as the measured one does,
and the MPC compensates that lag (a scenario has one tau). ``merge_into``
keeps the entries of an existing file that a new calibration does not
replace (a file built up by ``rtvla calibrate led``, then ``rtvla calibrate
sway``); an older file's ``command.tau`` (once written beside ``plant.tau``,
equal to it) is dropped with a note on stderr (a different one is an error).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Iterable, Optional

from rtvla.analysis.calibration.estimate import Estimate

# Estimate name -> the (scenario section, field)s it sets
FIELDS = {"t_camera": (("delays", "t_camera"),), "t_readout": (("delays", "t_readout"),),
          "t_proprio": (("delays", "t_proprio"),), "tau": (("plant", "tau"),)}
SECTIONS = ("delays", "plant", "command")
_HEADER = "# rtvla calibrate: uncertainties are standard errors (one sigma)"
_ENTRY = re.compile(r"^\s+(\w+):\s*([^#\s]+)\s*(#.*)?$")
_SECTION = re.compile(r"^(\w+):\s*(#.*)?$")
_EXTRA = re.compile(r"^# not a scenario field: (\S+) = ")
_NOTE = "# note: "
_WARNING = re.compile(r"^# warning \(([^)]*)\): ")


def _entry(e: Estimate, source: str) -> tuple[float, str]:
    return e.value, f"# +- {e.uncertainty:.6f} s, n = {e.n}, {source}"


def parse(text: str) -> tuple[dict, dict]:
    """``({(section, field): (value, comment)}, {extra name or note: comment line})`` of a delays file."""
    entries, extras, section = {}, {}, None
    for line in text.splitlines():
        m = _SECTION.match(line)
        if m:
            section = m.group(1)
            continue
        m = _ENTRY.match(line)
        if m and section:
            entries[(section, m.group(1))] = (float(m.group(2)), (m.group(3) or "").strip())
        elif _EXTRA.match(line):
            extras[_EXTRA.match(line).group(1)] = line
        elif line.startswith(_NOTE) or _WARNING.match(line):
            extras[line] = line
    return entries, extras


def render(entries: dict, extras: Iterable[str] = ()) -> str:
    lines = [_HEADER]
    for sec in SECTIONS:
        keys = [k for (s, k) in entries if s == sec]
        if not keys:
            continue
        lines.append(f"{sec}:")
        for k in keys:
            v, c = entries[(sec, k)]
            lines.append(f"  {k}: {v:.6f}" + (f"  {c}" if c else ""))
    lines += list(extras)
    return "\n".join(lines) + "\n"


def delays_yaml(estimates: Iterable[Estimate], source: str, extras: Iterable[Estimate] = (),
                notes: Iterable[str] = (), merge_into: Optional[str] = None, warnings: Iterable[str] = ()) -> str:
    """The YAML text (module docstring) for ``estimates`` (named as in
    ``FIELDS``); ``extras`` (e.g. the screen latency), ``notes`` and
    ``warnings`` become comments (a merge drops the earlier warnings of the
    same ``source``: the new calibration replaces its numbers and theirs).
    ``merge_into``: the text of an existing file whose other entries are
    kept (but not its ``command.tau``: see the module docstring)."""
    entries, lines = parse(merge_into) if merge_into else ({}, {})
    retired = entries.pop(("command", "tau"), None)  # no longer a scenario field
    if retired is not None and retired[0] != entries.get(("plant", "tau"), (None,))[0]:
        raise ValueError(f"delays_yaml: the file to merge into has command.tau = {retired[0]!r}, which is no "
                         f"longer a scenario field, and no plant.tau equal to it; the MPC compensates plant.tau: "
                         f"write the measured lag as plant: {{tau: ...}} and delete command.tau")
    if retired is not None:
        print(f"note: delays_yaml: the file merged into has command.tau ({retired[0]}), no longer a scenario "
              f"field (the MPC uses plant.tau, equal to it): dropped", file=sys.stderr)
    for e in estimates:
        if e.name not in FIELDS:
            raise ValueError(f"delays_yaml: {e.name!r} is not a scenario field; the fields are {list(FIELDS)}")
        for key in FIELDS[e.name]:
            entries[key] = _entry(e, source)
    for e in extras:
        lines[e.name] = (f"# not a scenario field: {e.name} = {e.value:.6f} +- {e.uncertainty:.6f} s "
                         f"({source})")
    for n in notes:
        lines[_NOTE + n] = _NOTE + n
    lines = {k: v for k, v in lines.items() if (m := _WARNING.match(v)) is None or m.group(1) != source}
    for w in warnings:
        line = f"# warning ({source}): {' '.join(str(w).split())}"
        lines[line] = line
    return render(entries, lines.values())


def write_delays_yaml(path, estimates, source: str, extras=(), notes=(), merge: bool = False,
                      warnings=()) -> str:
    """Write (or, with ``merge``, update) the delays file at ``path``; returns its text."""
    path = Path(path)
    old = path.read_text() if merge and path.is_file() else None
    text = delays_yaml(estimates, source, extras, notes, old, warnings)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text
