"""The throttle: the simulated operator, its learning rule, the keyboard, and the server's bound and cap."""

import io
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

from rtvla.models import operator as op
from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.operator import OperatorMemory, daily_target, learn
from rtvla.models.tasks import PhaseSpec, Task, TaskObject
from rtvla.systems.messages import SpeedProfile
from rtvla.systems.server.speed_throttle import SpeedThrottle, throttled
from rtvla.systems.world.keyboard_throttle import KeyboardThrottle, lever_after
from rtvla.systems.world.throttle_operator import ThrottleOperator

KIN = ToolKinematics()


def two_step_task():
    objs = (TaskObject("a", (0.40, 0.05, 0.10)), TaskObject("b", (0.37, 0.05, 0.10)))
    phases = (PhaseSpec("go_a", "transit", "a", (0, 0, 0), 0.005, 1.0),
              PhaseSpec("press_b", "contact", "b", (0, 0, 0), 0.001, 1.0, 0.2, max_speed=0.05))
    task = Task("two", objs, phases)
    return task, {o.name: np.asarray(o.nominal) for o in objs}


# ------------------------------------------------------------- the server stage

# What a model might say: any positive speed, or garbage (nan, inf, zero, negative).
ANY_FACTOR = st.one_of(st.floats(min_value=1e-6, max_value=1e6), st.floats(max_value=0.0),
                       st.sampled_from([math.nan, math.inf, -math.inf]))


@settings(max_examples=300, deadline=None)
@given(factors=st.lists(ANY_FACTOR, min_size=1, max_size=20),
       throttle=st.floats(allow_nan=True, allow_infinity=True),
       bound=st.floats(min_value=1.0, max_value=10.0), cap=st.floats(min_value=0.1, max_value=10.0))
def test_throttled_factors_never_exceed_the_cap_and_stay_within_the_bound(factors, throttle, bound, cap):
    out = throttled(np.array(factors), throttle, bound, cap)
    assert np.all(np.isfinite(out)) and np.all(out > 0) and np.all(out <= cap)
    f = np.array(factors)
    base = np.where(np.isfinite(f) & (f > 0), f, 1.0)
    ratio = out / base
    uncapped = out < cap
    assert np.all(ratio[uncapped] <= bound * (1 + 1e-12)) and np.all(ratio[uncapped] >= (1 - 1e-12) / bound)


def test_speed_throttle_system_multiplies_the_adapters_factors():
    s = SpeedThrottle(bound=1.5, cap=3.0)
    c = s.CreateDefaultContext()
    s.GetInputPort("speed_factors").FixValue(c, SpeedProfile(7, np.array([1.0, 2.0, 2.5])))
    s.GetInputPort("throttle").FixValue(c, [2.0])  # beyond the bound: 1.5
    out = s.GetOutputPort("speed_factors").Eval(c)
    assert out.chunk_id == 7 and np.allclose(out.factors, [1.5, 3.0, 3.0])
    s.GetInputPort("throttle").FixValue(c, [0.5])
    assert np.allclose(s.GetOutputPort("speed_factors").Eval(c).factors, [1 / 1.5, 2 / 1.5, 2.5 / 1.5])
    s.GetInputPort("speed_factors").FixValue(c, None)
    assert s.GetOutputPort("speed_factors").Eval(c) is None
    with pytest.raises(ValueError, match="cap"):
        SpeedThrottle(bound=1.5, cap=0.0)
    with pytest.raises(ValueError, match="bound"):
        SpeedThrottle(bound=0.5, cap=3.0)


# ------------------------------------------------------------- the operator system

class OperatorHarness:
    def __init__(self, levers, lead=0.0, seed=3):
        self.task, objs = two_step_task()
        self.goals = self.task.goals(objs)
        self.op = ThrottleOperator(self.task, objs, OperatorMemory(lever=levers, lead=lead), bound=2.0,
                                   reaction_mean=0.3, reaction_spread=0.1, seed=seed, period=0.02, kinematics=KIN)
        self.sim = Simulator(self.op)
        self.c = self.sim.get_mutable_context()

    def see(self, q, s):
        self.op.GetInputPort("q").FixValue(self.c, np.asarray(q, float))
        self.op.GetInputPort("progress").FixValue(self.c, [float(s)])

    def throttle(self):
        return float(self.op.GetOutputPort("throttle").Eval(self.c)[0])


def test_the_operator_acts_on_the_step_it_saw_one_reaction_time_ago():
    h = OperatorHarness(levers=(1.0, -1.0))
    far = KIN.inverse(h.goals[0] + [0.0, 0.0, 0.05])
    h.see(far, 0.5)  # in go_a: lever 1, throttle 2
    h.sim.AdvanceTo(1.0)
    assert h.throttle() == pytest.approx(2.0)
    h.see(far, 1.5)  # press_b begins at t = 1.0: lever -1
    changed = None
    for k in range(1, 40):
        h.sim.AdvanceTo(1.0 + 0.02 * k)
        if changed is None and h.throttle() < 1.0:
            changed = 0.02 * k
    assert h.throttle() == pytest.approx(0.5)
    # The person reacts after 0.2..0.4 s (decided every 20 ms).
    assert 0.2 - 1e-9 <= changed <= 0.42 + 1e-9
    reactions = [h.op.reaction_time(k) for k in range(500)]
    assert 0.2 <= min(reactions) and max(reactions) <= 0.4 and np.std(reactions) > 0.04
    assert reactions == [OperatorHarness((1.0, -1.0)).op.reaction_time(k) for k in range(500)]  # seeded


def test_the_operator_slows_ahead_of_a_slower_step_within_its_lead():
    h = OperatorHarness(levers=(1.0, -1.0), lead=0.02)
    near = KIN.inverse(h.goals[0] + [0.0, 0.0, 0.01])  # 1 cm from go_a's end, still in go_a
    assert h.op.lever_for(0.9, KIN.position(near)) == -1.0
    far = KIN.inverse(h.goals[0] + [0.0, 0.0, 0.05])
    assert h.op.lever_for(0.9, KIN.position(far)) == 1.0
    h.see(near, 0.9)
    h.sim.AdvanceTo(1.0)
    assert h.throttle() == pytest.approx(0.5)


def test_the_operator_checks_its_memory_against_the_task():
    task, objs = two_step_task()
    with pytest.raises(ValueError, match="3 levers, the task 'two' has 2 steps"):
        ThrottleOperator(task, objs, OperatorMemory(lever=(0, 0, 0)), bound=1.5, kinematics=KIN)
    with pytest.raises(ValueError, match="bound"):
        ThrottleOperator(task, objs, OperatorMemory(lever=(0, 0)), bound=1.0, kinematics=KIN)
    with pytest.raises(ValueError, match="reaction time"):
        ThrottleOperator(task, objs, OperatorMemory(lever=(0, 0)), bound=1.5, reaction_mean=0.1,
                         reaction_spread=0.2, kinematics=KIN)
    with pytest.raises(ValueError, match="lever"):
        OperatorMemory(lever=(0.0, 1.5))


# ------------------------------------------------------------- learning

STARTS, ENDS = np.array([0.0, 2.0, 4.0]), np.array([2.0, 4.0, 6.0])


def test_a_failure_slows_its_step_and_a_missed_target_pushes_the_others():
    m = OperatorMemory.fresh(3)
    m1 = learn(m, [(1, 3.5)], STARTS, ENDS, episode_time=30.0, target=20.0)  # late in step 1; target missed
    assert m1.lever == (op.PUSH, -op.FAIL_STEP, op.PUSH) and m1.lead == m.lead
    assert m1.cooldown == (0, op.COOLDOWN, 0)
    # While it cools down, step 1 is not pushed; the target beaten: the others a little.
    m2 = learn(m1, [], STARTS, ENDS, episode_time=10.0, target=20.0)
    assert m2.lever == pytest.approx((op.PUSH + op.PUSH_BEATEN, -op.FAIL_STEP, op.PUSH + op.PUSH_BEATEN))
    for _ in range(op.COOLDOWN):
        m2 = learn(m2, [], STARTS, ENDS, episode_time=30.0, target=20.0)
    assert m2.lever[1] > -op.FAIL_STEP and max(m2.lever) == 1.0  # pushed again, clipped at 1


def test_an_early_failure_teaches_to_slow_down_sooner():
    m = OperatorMemory.fresh(3)
    m1 = learn(m, [(2, 4.1)], STARTS, ENDS, episode_time=math.nan, target=20.0)  # 5 % into step 2
    assert m1.lead == pytest.approx(m.lead * op.LEAD_GROWTH)
    for _ in range(10):
        m1 = learn(m1, [(2, 4.1)], STARTS, ENDS, episode_time=math.nan, target=20.0)
    assert m1.lead == op.LEAD_MAX and m1.lever[2] == -1.0


def test_the_daily_target_beats_the_previous_day():
    assert daily_target([10.0, 12.0, math.nan, 14.0]) == pytest.approx(op.TARGET_GAIN * 12.0)
    assert daily_target([], first_time=20.0) == pytest.approx(op.TARGET_GAIN * 20.0)
    assert daily_target([math.nan]) == math.inf
    m = OperatorMemory(lever=(0.5, -0.25), lead=0.03, cooldown=(0, 2))
    assert OperatorMemory.from_dict(m.as_dict()) == m


# ------------------------------------------------------------- the keyboard

def test_keys_move_the_lever_in_notches_within_its_range():
    assert lever_after(0.0, "+") == 0.25 and lever_after(0.0, "k=") == 0.5
    assert lever_after(0.0, "\x1b[A\x1b[A\x1b[B") == 0.25
    assert lever_after(0.5, "-----------") == -1.0 and lever_after(0.0, "++++++++") == 1.0
    assert lever_after(0.75, "j 0") == 0.0 and lever_after(0.25, "xyz") == 0.25


class FakeKeys:
    def __init__(self, script):
        self.script = dict(script)  # {read number: keys}
        self.n = 0

    def read(self):
        self.n += 1
        return self.script.get(self.n, "")


def test_the_keyboard_throttle_follows_the_keys_and_says_so():
    echo = io.StringIO()
    kb = KeyboardThrottle(bound=2.0, keys=FakeKeys({3: "++", 10: "-", 20: "0"}), period=0.02, echo=echo)
    sim = Simulator(kb)
    c = sim.get_mutable_context()
    sim.AdvanceTo(0.1)
    assert kb.GetOutputPort("throttle").Eval(c)[0] == pytest.approx(2 ** 0.5)
    sim.AdvanceTo(0.3)
    assert kb.GetOutputPort("throttle").Eval(c)[0] == pytest.approx(2 ** 0.25)
    sim.AdvanceTo(0.5)
    assert kb.GetOutputPort("throttle").Eval(c)[0] == 1.0
    assert echo.getvalue().count("throttle") == 3 and "throttle 1.41x" in echo.getvalue()


def test_a_keyboard_run_needs_a_terminal_and_the_wall_clock(tmp_path, capsys):
    from rtvla.cli import main

    base = "{plant: {kind: lag}, throttle: {kind: keyboard}, duration: 0.5"
    assert main(["simulate", "--scenario", "latch", "--set", base + "}", "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert "'keyboard' needs realtime_rate > 0" in capsys.readouterr().err
    assert main(["simulate", "--scenario", "latch", "--set", base + ", realtime_rate: 1.0}",
                 "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert "stdin is not a terminal" in capsys.readouterr().err
