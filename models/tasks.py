"""Tasks as phase lists: where execution speed turns into success or failure.

We cannot simulate cloth or 0.2 mm PCB insertion contact here, and do not need
to (docs/design.md, The task world): a task is a sequence of **phases**, each with a goal for the
tool position relative to an object whose position is randomised per episode,
a tolerance checked on the *true* arm at the end of the phase, and, where
physics would punish speed (a sleeve slipping, a latch bouncing, a shield
jamming), a limit on the tool's speed or acceleration during the phase.

Each phase also defines the demonstration: it lasts ``duration`` seconds at
1x, of which the last ``dwell`` seconds are spent settling on the goal -- the
slow, careful end of a teleoperated approach. That is what "1x" means for
the speed factor.

The three tasks of the paper (section 6):

- ``shirt_folding``: flatten, two half-folds, two sleeve folds, place the
  folded shirt in the upper right corner.
- ``place_into_fixture``: five PCBs into their shields (three pins aligned),
  then each shield into the fixture with a 0.2 mm margin.
- ``pick_and_latch``: four workpieces from their own fixtures into a new
  fixture, then latch the top half on.

Numbers are documented estimates: tolerances from the parts' clearances
(0.2 mm fixture margin from the paper; pin alignment ~0.3 mm), contact
limits from what slips or bounces (a sleeve pinched by a gripper slips above
~0.15 m/s; a latch bounces above ~2 m/s^2), demonstration durations from a
slow teleoperator. ``Task.human_time`` is the time a casual human moving in the
robot's style (grabs, no in-hand manipulation, a comfortable repeatable pace)
would take: our estimate from timing such motions, to stand beside
demonstration and robot times, not a measurement from the paper: the
phase durations below are written at that pace, and a demonstration is
``DEMO_PACE`` times slower.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

KINDS = ("transit", "approach", "precise", "contact", "grasp", "release")
PRECISE_KINDS = ("precise", "contact", "grasp")


@dataclass(frozen=True)
class PhaseSpec:
    """One phase of a task.

    Args:
        name: unique within the task.
        kind: one of ``KINDS``; ``precise``, ``contact`` and ``grasp`` are the
            bottleneck kinds, where speed-ups cost precision.
        target: the object the goal is relative to.
        offset: tool position relative to the target object (m, world axes).
        tolerance: allowed distance of the true tool position from the goal
            at the end of the phase (m, > 0).
        duration: demonstration time of the phase at 1x (s, > 0).
        dwell: the last part of ``duration`` spent settling on the goal (s,
            in [0, duration)).
        max_speed: tool speed limit during the phase (m/s), or None.
        max_accel: tool acceleration limit during the phase (m/s^2), or None.
    """

    name: str
    kind: str
    target: str
    offset: tuple = (0.0, 0.0, 0.0)
    tolerance: float = 0.01
    duration: float = 1.0
    dwell: float = 0.0
    max_speed: float | None = None
    max_accel: float | None = None

    @property
    def precise(self) -> bool:
        return self.kind in PRECISE_KINDS


@dataclass(frozen=True)
class TaskObject:
    """An object: nominal position (m, world) and the half-range of its uniform
    per-episode randomisation (m, per axis)."""

    name: str
    nominal: tuple
    spread: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Task:
    """A task: its objects, its phases in order, and the human reference time (s)."""

    name: str
    objects: tuple
    phases: tuple
    description: str = ""

    def __post_init__(self):
        validate_task(self)

    @property
    def object_names(self) -> tuple:
        return tuple(o.name for o in self.objects)

    @property
    def human_time(self) -> float:
        """Our estimate of a casual human's time for the task (s): the phases at
        human pace (see ``DEMO_PACE``)."""
        return self.demo_time / DEMO_PACE

    @property
    def demo_time(self) -> float:
        """Total demonstration time at 1x (s)."""
        return float(sum(p.duration for p in self.phases))

    def phase_ends(self) -> np.ndarray:
        """(P,) demonstration times at which each phase ends (s)."""
        return np.cumsum([p.duration for p in self.phases])

    def speed_schedule(self, transit: float, other: float) -> tuple:
        """``(ends, factors)`` for ``SpeedAdapter(schedule=...)``: transit
        phases at ``transit``, every other phase at ``other``."""
        factors = np.array([transit if p.kind == "transit" else other for p in self.phases], dtype=float)
        return self.phase_ends(), factors

    def phase_at(self, s: float) -> int:
        """Index of the phase running at demonstration time ``s`` (the last one past the end)."""
        return int(min(np.searchsorted(self.phase_ends(), s, side="right"), len(self.phases) - 1))

    def sample_objects(self, seed: int) -> dict:
        """Object positions for an episode: nominal + U(-spread, spread), seeded."""
        rng = np.random.default_rng([int(seed), 7919])
        return {o.name: np.asarray(o.nominal, float) + rng.uniform(-1, 1, 3) * np.asarray(o.spread, float)
                for o in self.objects}

    def goals(self, objects: dict) -> np.ndarray:
        """(P, 3) tool-position goals (m) for the given object positions."""
        return np.array([np.asarray(objects[p.target], float) + np.asarray(p.offset, float) for p in self.phases])


def validate_task(task: Task) -> None:
    """Raise ValueError naming the task, phase and field that is wrong."""
    where = f"task {task.name!r}"
    if not task.phases:
        raise ValueError(f"{where}: has no phases")
    names = [o.name for o in task.objects]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: object names must be unique, got {names}")
    for o in task.objects:
        for f in ("nominal", "spread"):
            v = np.asarray(getattr(o, f), float)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or (f == "spread" and np.any(v < 0)):
                raise ValueError(f"{where}: object {o.name!r}.{f} must be 3 finite values"
                                 f"{' >= 0' if f == 'spread' else ''}, got {getattr(o, f)!r}")
    seen = set()
    for p in task.phases:
        at = f"{where}, phase {p.name!r}"
        if p.name in seen:
            raise ValueError(f"{at}: phase names must be unique")
        seen.add(p.name)
        if p.kind not in KINDS:
            raise ValueError(f"{at}: kind must be one of {KINDS}, got {p.kind!r}")
        if p.target not in names:
            raise ValueError(f"{at}: target {p.target!r} is not an object of the task ({names})")
        if np.asarray(p.offset, float).shape != (3,):
            raise ValueError(f"{at}: offset must be 3 values, got {p.offset!r}")
        if not (math.isfinite(p.tolerance) and p.tolerance > 0):
            raise ValueError(f"{at}: tolerance must be > 0 m, got {p.tolerance!r}")
        if not (math.isfinite(p.duration) and p.duration > 0):
            raise ValueError(f"{at}: duration must be > 0 s, got {p.duration!r}")
        if not (math.isfinite(p.dwell) and 0 <= p.dwell < p.duration):
            raise ValueError(f"{at}: dwell must be in [0, duration), got {p.dwell!r}")
        for lim in ("max_speed", "max_accel"):
            v = getattr(p, lim)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{at}: {lim} must be None or > 0, got {v!r}")


# --------------------------------------------------------------------- tasks
# Workspace: the arm's tool sits at (0.42, 0, 0.23) m at HOME_Q; the table
# objects lie in front of it, x 0.28-0.50 m, |y| <= 0.22 m, z 0.05-0.20 m.
#
# Phase durations below are what a casual human would take; a teleoperated
# demonstration is slower by DEMO_PACE (the paper: demonstrations are slow,
# the robot should run 2-4x faster than them, near human speed).
DEMO_PACE = 2.2
# Transit goals are waypoints of free motion, not placements: only a gross
# miss (a collision, a wrong object) counts.
TRANSIT_TOL = 0.05
# Contact limits sit at about 2.5x the demonstration's own peak tool speed in
# the phase (the demonstrator inserted safely; a part jams, a sleeve slips
# well above that), so 2x passes and 3x does not.


def Phase(name, kind, target, offset=(0.0, 0.0, 0.0), tolerance=0.01, duration=1.0, dwell=0.0,  # noqa: N802
          max_speed=None, max_accel=None) -> "PhaseSpec":
    """A phase with human-pace ``duration``/``dwell``, stored at demonstration pace."""
    return PhaseSpec(name, kind, target, tuple(offset), tolerance, duration * DEMO_PACE, dwell * DEMO_PACE,
                     max_speed, max_accel)

def _shirt_folding() -> Task:
    objs = (
        TaskObject("shirt", (0.40, 0.0, 0.06), (0.02, 0.02, 0.0)),
        TaskObject("hem_left", (0.33, 0.10, 0.06), (0.015, 0.015, 0.0)),
        TaskObject("hem_right", (0.33, -0.10, 0.06), (0.015, 0.015, 0.0)),
        TaskObject("sleeve_left", (0.42, 0.16, 0.06), (0.015, 0.015, 0.0)),
        TaskObject("sleeve_right", (0.42, -0.16, 0.06), (0.015, 0.015, 0.0)),
        TaskObject("corner", (0.30, -0.20, 0.07), (0.01, 0.01, 0.0)),
    )
    up = (0.0, 0.0, 0.08)
    ph = (
        Phase("reach_shirt", "transit", "shirt", up, TRANSIT_TOL, 1.6),
        Phase("flatten", "contact", "shirt", (0.06, 0.0, 0.005), 0.01, 2.0, 0.3, max_speed=0.25),
        Phase("to_hem_left", "transit", "hem_left", up, TRANSIT_TOL, 1.4),
        Phase("grasp_hem_left", "grasp", "hem_left", (0.0, 0.0, 0.005), 0.004, 1.2, 0.4),
        Phase("half_fold_1", "transit", "hem_right", (0.0, 0.0, 0.05), TRANSIT_TOL, 1.8),
        Phase("release_1", "release", "hem_right", (0.0, 0.0, 0.02), 0.008, 0.8, 0.2),
        Phase("to_sleeve_left", "transit", "sleeve_left", up, TRANSIT_TOL, 1.4),
        Phase("grasp_sleeve_left", "grasp", "sleeve_left", (0.0, 0.0, 0.004), 0.003, 1.2, 0.4),
        Phase("fold_sleeve_left", "contact", "shirt", (0.0, 0.04, 0.02), 0.006, 1.8, 0.3, max_speed=0.15),
        Phase("to_sleeve_right", "transit", "sleeve_right", up, TRANSIT_TOL, 1.4),
        Phase("grasp_sleeve_right", "grasp", "sleeve_right", (0.0, 0.0, 0.004), 0.003, 1.2, 0.4),
        Phase("fold_sleeve_right", "contact", "shirt", (0.0, -0.04, 0.02), 0.006, 1.8, 0.3, max_speed=0.15),
        Phase("to_hem_bottom", "transit", "shirt", (-0.06, 0.0, 0.08), TRANSIT_TOL, 1.2),
        Phase("grasp_hem_bottom", "grasp", "shirt", (-0.06, 0.0, 0.005), 0.004, 1.2, 0.4),
        Phase("half_fold_2", "transit", "shirt", (0.05, 0.0, 0.05), TRANSIT_TOL, 1.8),
        Phase("carry_to_corner", "transit", "corner", (0.0, 0.0, 0.06), TRANSIT_TOL, 1.6),
        Phase("place_in_corner", "precise", "corner", (0.0, 0.0, 0.01), 0.01, 1.0, 0.3),
    )
    return Task("shirt_folding", objs, ph,
                description="flatten, two half-folds, two sleeve folds, place in the upper right corner")


def _place_into_fixture() -> Task:
    objs = [TaskObject("fixture", (0.30, -0.15, 0.06), (0.01, 0.01, 0.0))]
    phases = []
    for i in range(5):
        y = -0.08 + 0.04 * i
        objs.append(TaskObject(f"pcb{i}", (0.46, y + 0.02, 0.06), (0.015, 0.01, 0.0)))
        objs.append(TaskObject(f"shield{i}", (0.38, y, 0.06), (0.01, 0.01, 0.0)))
    for i in range(5):
        phases += [
            Phase(f"to_pcb{i}", "transit", f"pcb{i}", (0.0, 0.0, 0.06), TRANSIT_TOL, 1.0),
            Phase(f"grasp_pcb{i}", "grasp", f"pcb{i}", (0.0, 0.0, 0.003), 0.001, 0.9, 0.3),
            Phase(f"to_shield{i}", "transit", f"shield{i}", (0.0, 0.0, 0.05), TRANSIT_TOL, 1.0),
            # Three through-holes onto three pins: ~0.3 mm of play.
            Phase(f"pcb{i}_onto_pins", "precise", f"shield{i}", (0.0, 0.0, 0.008), 0.0003, 1.2, 0.5,
                  max_speed=0.13),
        ]
    for i in range(5):
        phases += [
            Phase(f"grasp_shield{i}", "grasp", f"shield{i}", (0.0, 0.0, 0.01), 0.001, 1.0, 0.3),
            Phase(f"to_fixture{i}", "transit", "fixture", (0.0, 0.02 * i, 0.05), TRANSIT_TOL, 1.0),
            # The fixture's margin is 0.2 mm (paper, section 6).
            Phase(f"shield{i}_into_fixture", "contact", "fixture", (0.0, 0.02 * i, 0.012), 0.0002, 1.3, 0.5,
                  max_speed=0.10),
        ]
    return Task("place_into_fixture", tuple(objs), tuple(phases),
                description="5 PCBs into their shields (three pins aligned), each shield into the fixture "
                            "with a 0.2 mm margin")


def _pick_and_latch() -> Task:
    objs = [TaskObject("new_fixture", (0.34, 0.0, 0.06), (0.01, 0.01, 0.0)),
            TaskObject("top_half", (0.46, -0.16, 0.06), (0.01, 0.01, 0.0))]
    phases = []
    for i in range(4):
        objs.append(TaskObject(f"fixture{i}", (0.46, -0.09 + 0.06 * i, 0.06), (0.01, 0.01, 0.0)))
    for i in range(4):
        phases += [
            Phase(f"to_piece{i}", "transit", f"fixture{i}", (0.0, 0.0, 0.06), TRANSIT_TOL, 1.0),
            Phase(f"grasp_piece{i}", "grasp", f"fixture{i}", (0.0, 0.0, 0.004), 0.0008, 1.0, 0.3),
            Phase(f"carry_piece{i}", "transit", "new_fixture", (-0.03 + 0.02 * i, 0.0, 0.06), TRANSIT_TOL, 1.1),
            Phase(f"place_piece{i}", "precise", "new_fixture", (-0.03 + 0.02 * i, 0.0, 0.01), 0.0005, 1.1, 0.4,
                  max_speed=0.15),
        ]
    phases += [
        Phase("to_top_half", "transit", "top_half", (0.0, 0.0, 0.06), TRANSIT_TOL, 1.1),
        Phase("grasp_top_half", "grasp", "top_half", (0.0, 0.0, 0.005), 0.0008, 1.0, 0.3),
        Phase("carry_top_half", "transit", "new_fixture", (0.0, 0.0, 0.07), TRANSIT_TOL, 1.3),
        Phase("align_latch", "precise", "new_fixture", (0.0, 0.0, 0.03), 0.0003, 1.2, 0.5, max_speed=0.12),
        # A latch snapped on too hard bounces off.
        Phase("press_latch", "contact", "new_fixture", (0.0, 0.0, 0.022), 0.0005, 1.0, 0.3, max_accel=2.0),
    ]
    return Task("pick_and_latch", tuple(objs), tuple(phases),
                description="4 workpieces from their own fixtures into a new fixture, then latch the top half on")


@functools.cache
def tasks() -> dict:
    """The named tasks: ``{name: Task}``."""
    return {t.name: t for t in (_shirt_folding(), _place_into_fixture(), _pick_and_latch())}


def get_task(name: str) -> Task:
    """The task named ``name``, or a ValueError listing the known ones."""
    known = tasks()
    if name not in known:
        raise ValueError(f"unknown task {name!r}; the tasks are: {', '.join(sorted(known))}")
    return known[name]
