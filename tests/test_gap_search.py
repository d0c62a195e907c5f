"""The joint search over sets of effects, the bounds, the look-alikes and the
excitation that separates them (small seeded synthetic logs)."""

import numpy as np
import pytest

from rtvla.analysis.gap.excitation import read_excitation, suggest_excitation, write_excitation
from rtvla.analysis.gap.fit import LOOKALIKE_MARGIN, analyse_gap, prepare
from rtvla.analysis.gap.model import ServoModel
from rtvla.analysis.gap.report import markdown
from rtvla.analysis.gap.synthetic import make_log
from rtvla.analysis.gap.words import bound_flags

NOMINAL = ServoModel(0.15, 0.004, 0.05)


def test_a_pair_beats_a_single_pinned_at_its_bound():
    # A slower lag and a dead time: alone, an over-damped second order (zeta pinned at its
    # search bound 1.5) explains more than either; one effect at a time stops there.
    s = make_log([("lag_tau", {"tau": 0.26}), ("dead_time", {"d": 0.02})], seed=4, duration=5.0)
    data = prepare(s.log, 0.004, 0.05)
    r = analyse_gap(data, NOMINAL, candidates=["second_order", "lag_tau", "dead_time", "backlash"])
    first = r.steps[0].candidates[0]
    assert first.names == ("second_order",)
    assert ("zeta", "upper", list(range(6)), 1.5) in bound_flags("second_order", first.params["second_order"])
    assert set(r.found) == {"lag_tau", "dead_time"}
    assert np.median(r.final.effects["lag_tau"]["tau"]) == pytest.approx(0.26, rel=0.05)
    assert np.median(r.final.effects["dead_time"]["d"]) == pytest.approx(0.02, rel=0.1)
    md = markdown(r)
    assert "## The best sets" in md and "| 1 | lag_tau+dead_time |" in md
    # the pinned single is listed with its flag, and described as what its numbers say
    row = next(line for line in md.splitlines() if line.startswith("| ") and "| second_order |" in line
               and "at its upper bound" in line)
    assert "zeta at its upper bound (1.5 -)" in row and "not an identification" in row


def test_a_convenience_bound_is_widened_and_refitted():
    # tau = 0.9 s lies beyond the lag's search range (up to 0.6 s, a convenience, not physics)
    s = make_log([("lag_tau", {"tau": 0.9})], seed=4, duration=5.0)
    r = analyse_gap(prepare(s.log, 0.004, 0.05), NOMINAL, candidates=["lag_tau", "dead_time"])
    assert r.found == ["lag_tau"]
    assert r.steps[0].candidates[0].params["lag_tau"]["tau"] == pytest.approx(np.full(6, 0.6))  # the first fit
    assert r.chosen.widened == [("lag_tau", "tau")]
    assert np.median(r.final.effects["lag_tau"]["tau"]) == pytest.approx(0.9, rel=0.03)
    assert bound_flags("lag_tau", r.chosen.params["lag_tau"], r.chosen.bounds) == []
    md = markdown(r)
    assert "refitted with it widened" in md and "not an identification" not in md.split("## The best sets")[0]


def _slow_log(seed, commands=None):
    # Slow moves and a 1 mrad sensor: a 10 ms dead time and a 10 ms slower lag look alike.
    kw = dict(move_times=(3.0, 4.0), amplitude=0.1) if commands is None else dict(commands=commands)
    return make_log([("dead_time", {"d": 0.01})], seed=seed, duration=8.0, noise=0.001, **kw)


CANDIDATES = ["lag_tau", "dead_time", "second_order"]


def test_look_alikes_are_given_and_the_suggested_excitation_separates_them(tmp_path):
    s = _slow_log(2)
    data = prepare(s.log, 0.004, 0.05)
    r = analyse_gap(data, NOMINAL, candidates=CANDIDATES, max_effects=2)
    assert r.found == ["dead_time"] and [c.name for c in r.lookalikes] == ["lag_tau"]
    assert r.lookalikes[0].score <= (1 + LOOKALIKE_MARGIN) * r.chosen.score
    md = markdown(r)
    assert "**Too close to call**: lag_tau" in md and "lag time constant vs dead time" in md
    assert "The alternative, lag_tau:" in md and "slower than the scenario's" in md
    # the same kind of log again does not tell them apart
    control = analyse_gap(prepare(_slow_log(3).log, 0.004, 0.05), NOMINAL, candidates=CANDIDATES, max_effects=2)
    assert [c.name for c in control.lookalikes] == ["lag_tau"]
    exc = suggest_excitation([r.chosen.model] + [c.model for c in r.lookalikes], data, duration=8.0)
    assert exc.separation > 3 * exc.separation_log
    y = data.y_grid  # within the log's commanded range
    assert np.all(exc.commands >= y.min(axis=0) - 1e-9) and np.all(exc.commands <= y.max(axis=0) + 1e-9)
    path = tmp_path / "excite.csv"
    write_excitation(path, exc)
    t, q = read_excitation(path)
    assert np.allclose(q, exc.commands, atol=1e-7) and np.allclose(t, exc.t)
    # recorded on the (synthetic) arm: the truth wins and the look-alike falls out of the margin
    again = analyse_gap(prepare(_slow_log(3, commands=(t, q)).log, 0.004, 0.05), NOMINAL, candidates=CANDIDATES,
                        max_effects=2)
    assert again.found == ["dead_time"] and again.lookalikes == []
    alt = next(c for c in again.ranking if c.names == ("lag_tau",))
    assert alt.score > (1 + LOOKALIKE_MARGIN) * again.chosen.score


def test_suggest_excitation_needs_two_models():
    s = _slow_log(2)
    with pytest.raises(ValueError, match="at least two candidate models"):
        suggest_excitation([NOMINAL], prepare(s.log, 0.004, 0.05))
