"""The three tasks' phase lists, and the TaskMonitor on constructed trajectories."""

import itertools

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.tasks import PRECISE_KINDS, PhaseSpec, Task, TaskObject, get_task, tasks
from rtvla.systems.world.task_monitor import CAUSES, TaskMonitor

KIN = ToolKinematics()


@pytest.mark.parametrize("name", sorted(tasks()))
def test_phase_lists_validate_and_every_goal_is_reachable(name):
    task = get_task(name)
    assert all(p.tolerance > 0 and p.duration > 0 for p in task.phases)
    assert any(p.kind in PRECISE_KINDS for p in task.phases)
    assert 2.0 <= task.demo_time / task.human_time <= 4.0  # demonstrations are 2-4x slower than a human
    # Every goal, at every corner of its object's randomisation box, has an IK solution.
    objs = {o.name: o for o in task.objects}
    for p in task.phases:
        o = objs[p.target]
        for signs in itertools.product((-1, 1), repeat=2):
            pos = np.asarray(o.nominal) + np.asarray(o.spread) * np.array([signs[0], signs[1], 0])
            goal = pos + np.asarray(p.offset)
            assert KIN.inverse(goal) is not None, (p.name, goal)


def test_the_papers_task_structure():
    shirt = get_task("shirt_folding")
    names = [p.name for p in shirt.phases]
    assert "flatten" in names and "half_fold_1" in names and "half_fold_2" in names
    assert "fold_sleeve_left" in names and "fold_sleeve_right" in names and names[-1] == "place_in_corner"
    fix = get_task("place_into_fixture")
    assert sum(p.name.endswith("_onto_pins") for p in fix.phases) == 5
    into = [p for p in fix.phases if p.name.endswith("_into_fixture")]
    assert len(into) == 5 and all(p.tolerance == 0.0002 for p in into)
    latch = get_task("pick_and_latch")
    assert sum(p.name.startswith("place_piece") for p in latch.phases) == 4
    assert latch.phases[-1].name == "press_latch" and latch.phases[-1].max_accel is not None


def test_objects_are_randomised_by_seed():
    t = get_task("place_into_fixture")
    a, b, c = t.sample_objects(1), t.sample_objects(1), t.sample_objects(2)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert any(not np.array_equal(a[k], c[k]) for k in a)
    for o in t.objects:
        assert np.all(np.abs(a[o.name] - np.asarray(o.nominal)) <= np.asarray(o.spread) + 1e-12)


@pytest.mark.parametrize("change,word", [
    (dict(tolerance=0.0), "tolerance"),
    (dict(duration=-1.0), "duration"),
    (dict(kind="dance"), "kind"),
    (dict(target="moon"), "target"),
    (dict(dwell=5.0), "dwell"),
    (dict(max_speed=0.0), "max_speed"),
])
def test_bad_phases_are_named(change, word):
    args = dict(name="p", kind="transit", target="a", offset=(0, 0, 0), tolerance=0.01, duration=1.0, dwell=0.0,
                max_speed=None, max_accel=None)
    args.update(change)
    with pytest.raises(ValueError, match=f"phase 'p'.*{word}"):
        Task("t", (TaskObject("a", (0.4, 0, 0.1)),), (PhaseSpec(**args),))
    with pytest.raises(ValueError, match="unknown task 'laundry'"):
        get_task("laundry")


# ------------------------------------------------------------------ monitor

def small_task():
    objs = (TaskObject("a", (0.40, 0.05, 0.10)), TaskObject("b", (0.37, 0.05, 0.10)))
    phases = (
        PhaseSpec("go_a", "transit", "a", (0, 0, 0), 0.005, 1.0),
        PhaseSpec("press_b", "contact", "b", (0, 0, 0), 0.001, 1.0, 0.2, max_speed=0.05),
        PhaseSpec("back_a", "transit", "a", (0, 0, 0.02), 0.005, 1.0),
    )
    task = Task("small", objs, phases)
    return task, {o.name: np.asarray(o.nominal) for o in objs}


class MonitorHarness:
    def __init__(self, time_limit=10.0):
        self.task, self.objs = small_task()
        self.goals = self.task.goals(self.objs)
        self.qg = [KIN.inverse(g) for g in self.goals]
        self.m = TaskMonitor(self.task, self.objs, 0.004, time_limit, kinematics=KIN)
        self.sim = Simulator(self.m)
        self.c = self.sim.get_mutable_context()
        self.set(self.qg[0], 0.0)
        self.m.GetInputPort("v").FixValue(self.c, np.zeros(6))
        self.m.GetInputPort("policy_timeout").FixValue(self.c, [0.0])

    def set(self, q, s):
        self.m.GetInputPort("q").FixValue(self.c, np.asarray(q, float))
        self.m.GetInputPort("progress").FixValue(self.c, [float(s)])

    def run(self, t):
        self.sim.AdvanceTo(t)
        return dict(zip(TaskMonitor.STATUS_FIELDS, self.m.GetOutputPort("status").Eval(self.c)))


def test_monitor_success_when_every_goal_is_met():
    h = MonitorHarness()
    h.set(h.qg[0], 0.9)
    h.run(0.1)
    # Through press_b (speed-limited): 30 mm in 0.8 s (0.0375 m/s < 0.05), demo time in step.
    t = 0.1
    for k in range(201):
        a = k / 200
        h.set((1 - a) * h.qg[0] + a * h.qg[1], 1.0 + 0.9 * a + 0.05)
        t += 0.004
        st = h.run(t)
        assert st["outcome"] == 0, st
    assert 0.03 < st["peak_speed"] < 0.05
    h.set(h.qg[1], 2.01)  # leaves press_b on its goal
    h.run(t + 0.02)
    h.set(h.qg[2], 3.1)   # and back_a on its goal: done
    st = h.run(t + 0.04)
    assert st["outcome"] == 1 and st["progress"] == 1.0 and st["failure_cause"] == 0


def test_monitor_tolerance_missed_names_time_phase_and_cause():
    h = MonitorHarness()
    off = KIN.inverse(h.goals[0] + np.array([0.0, 0.0, 0.01]))  # 10 mm off, tolerance 5 mm
    h.set(off, 1.01)
    st = h.run(0.05)
    assert st["outcome"] == -1 and CAUSES[int(st["failure_cause"])] == "tolerance missed"
    assert int(st["failure_phase"]) == 0 and st["failure_time"] == pytest.approx(0.0)
    assert st["error"] == pytest.approx(0.01, rel=1e-3)


def test_monitor_contact_too_fast():
    h = MonitorHarness()
    h.set(h.qg[0], 1.2)
    h.run(0.02)  # go_a passed; now in the speed-limited press_b
    q_near = KIN.inverse(h.goals[1] + [0.0, 0.0, 0.01])
    h.set(q_near, 1.3)
    h.run(0.04)
    q_far = KIN.inverse(h.goals[1] + [0.0, 0.0, 0.009])  # 1 mm in one 4 ms tick: 0.25 m/s > 0.05
    h.set(q_far, 1.31)
    st = h.run(0.06)
    assert st["outcome"] == -1 and CAUSES[int(st["failure_cause"])] == "contact too fast"
    assert int(st["failure_phase"]) == 1 and st["peak_speed"] > 0.05


def test_monitor_timeout_and_policy_timeout():
    h = MonitorHarness(time_limit=0.1)
    st = h.run(0.2)
    assert st["outcome"] == -1 and CAUSES[int(st["failure_cause"])] == "timeout"
    assert st["failure_time"] == pytest.approx(0.1, abs=0.0041)
    h2 = MonitorHarness()
    h2.run(0.05)
    h2.m.GetInputPort("policy_timeout").FixValue(h2.c, [1.0])
    st = h2.run(0.1)
    assert CAUSES[int(st["failure_cause"])] == "policy timeout" and st["failure_time"] == pytest.approx(0.052, abs=0.0041)


def test_monitor_needs_every_object():
    task, objs = small_task()
    with pytest.raises(ValueError, match=r"no position given for objects \['b'\]"):
        TaskMonitor(task, {"a": objs["a"]}, 0.004, 10.0, kinematics=KIN)


# ------------------------------------------------------------- interventions

class InterventionHarness(MonitorHarness):
    def __init__(self, time_limit=10.0):
        self.task, self.objs = small_task()
        self.goals = self.task.goals(self.objs)
        self.qg = [KIN.inverse(g) for g in self.goals]
        self.m = TaskMonitor(self.task, self.objs, 0.004, time_limit, kinematics=KIN, interventions=True)
        self.sim = Simulator(self.m)
        self.c = self.sim.get_mutable_context()
        self.set(self.qg[0], 0.0)
        self.m.GetInputPort("v").FixValue(self.c, np.zeros(6))
        self.m.GetInputPort("policy_timeout").FixValue(self.c, [0.0])


def test_interventions_count_every_failure_and_the_episode_goes_on_to_success():
    h = InterventionHarness()
    q_near = KIN.inverse(h.goals[1] + [0.0, 0.0, 0.01])  # 10 mm above press_b's goal, ~32 mm from go_a's: a miss
    h.set(q_near, 1.01)
    st = h.run(0.02)
    assert st["outcome"] == 0 and st["interventions"] == 1 and int(st["phase"]) == 1
    # press_b too fast: counted once, then not checked again in that phase, not even at its end.
    h.set(q_near, 1.3)
    h.run(0.04)
    h.set(KIN.inverse(h.goals[1] + [0.0, 0.0, 0.005]), 1.31)  # 5 mm in 4 ms (the tick at 0.04): 1.25 m/s > 0.05
    h.run(0.06)
    h.set(q_near, 1.32)  # faster still, and 10 mm off its goal when press_b ends
    st = h.run(0.08)
    assert st["outcome"] == 0 and st["interventions"] == 2
    h.set(q_near, 2.01)
    st = h.run(0.10)
    assert st["interventions"] == 2 and int(st["phase"]) == 2
    h.set(h.qg[2], 3.1)  # back_a reached: the task is done, with two interventions
    st = h.run(0.12)
    assert st["outcome"] == 1 and st["interventions"] == 2
    # failure_* hold the first failure; the records hold every one, in order.
    assert int(st["failure_phase"]) == 0 and CAUSES[int(st["failure_cause"])] == "tolerance missed"
    recs = h.m.intervention_records(h.c)
    assert [(r["phase"], r["cause"]) for r in recs] == [("go_a", "tolerance missed"), ("press_b", "contact too fast")]
    assert recs[0]["time"] == pytest.approx(0.0, abs=0.0041) and recs[0]["s"] == pytest.approx(1.01)
    assert recs[1]["time"] == pytest.approx(0.04, abs=0.0041) and recs[1]["s"] == pytest.approx(1.31)


def test_without_interventions_the_same_miss_ends_the_episode_and_records_nothing():
    h = MonitorHarness()
    h.set(KIN.inverse(h.goals[0] + np.array([0.0, 0.0, 0.01])), 1.01)
    st = h.run(0.02)
    assert st["outcome"] == -1 and st["interventions"] == 0 and h.m.intervention_records(h.c) == []


def test_interventions_do_not_outlive_the_time_limit():
    h = InterventionHarness(time_limit=0.1)
    h.set(KIN.inverse(h.goals[0] + np.array([0.0, 0.0, 0.01])), 1.01)
    st = h.run(0.2)
    assert st["outcome"] == -1 and st["interventions"] == 1
    assert CAUSES[int(st["failure_cause"])] == "tolerance missed"  # the first failure; the episode ended on timeout
