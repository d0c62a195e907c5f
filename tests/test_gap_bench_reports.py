"""Over the harder bench's reports (docs/results/gap_bench_pairs.jsonl): no
verdict whose words contradict its fitted parameters, no parameter at its
search bound without its flag. The checks read the verdict's text and the
numbers independently of the code that wrote the words."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from rtvla.analysis.gap.model import EFFECTS

RECORDS = Path(__file__).resolve().parents[1] / "docs" / "results" / "gap_bench_pairs.jsonl"
TAU, T_PROPRIO = 0.15, 0.05  # the bench's nominal model


def _joints(text: str) -> list:
    return [int(x) for x in re.findall(r"\d+", text)]


def _groups(line: str, pattern: str) -> dict:
    """joint -> the word the line says about it, from 'joint(s) a, b: WORD' groups."""
    out = {}
    for js, word in re.findall(r"(joints? [\d, ]+?): " + pattern, line):
        for j in _joints(js):
            out[j] = word
    return out


def _set_lines(verdict: list) -> list:
    """[(lines of the chosen set), (lines of each look-alike)] from the verdict's text."""
    sets, cur = [], []
    for line in verdict:
        if line.startswith("The alternative, "):
            sets.append(cur)
            cur = []
        elif re.match(r"\s*\d+\. \*\*", line):
            cur.append(line.strip())
    sets.append(cur)
    return sets


def problems(verdict: list, chosen, lookalikes) -> list:
    """What in ``verdict`` contradicts the sets' numbers (empty: nothing)."""
    out = []
    sets = [chosen] + list(lookalikes) if chosen else []
    blocks = _set_lines(verdict)
    if not chosen:
        if not any("No effect needed" in line for line in verdict):
            out.append("no set chosen but the verdict does not say no effect is needed")
        return out
    if len(blocks) != len(sets):
        return [f"{len(sets)} sets but {len(blocks)} blocks of effect lines"]
    for c, lines in zip(sets, blocks):
        bounds = {(e, p): (lo, hi) for e, p, lo, hi in c["bounds"]}
        for name in c["names"]:
            line = next((x for x in lines if f"**{name}**" in x), None)
            if line is None:
                out.append(f"{name} not explained")
                continue
            v = {k: np.asarray(x, dtype=float) for k, x in c["params"][name].items()}
            n = next(iter(v.values())).size
            if name == "second_order":
                said = {j: w.split()[0].split("-")[0]
                        for j, w in _groups(line, r"(under-damped|critically damped|over-damped)").items()}
                for j in range(n):
                    z = v["zeta"][j]
                    want = "critically" if abs(z - 1) < 0.02 else "under" if z < 1 else "over"
                    if said.get(j) != want:
                        out.append(f"second_order joint {j}: zeta {z:.3g} but the words say {said.get(j)}-damped")
                if ("ringing at" in line) != bool(np.any(v["zeta"] < 0.98)):
                    out.append(f"second_order: 'ringing at' with zeta {v['zeta']}")
            if name == "dead_time":
                if ("too long" in line) != bool(np.any(v["d"] < 0)):
                    out.append(f"dead_time: 'too long' said wrongly for d {v['d']}")
                for j, word in _groups(line, r"(a negative dead time|the readings lag)").items():
                    if (word == "a negative dead time") != (v["d"][j] < 0):
                        out.append(f"dead_time joint {j}: d {v['d'][j]:.3g} but '{word}'")
            if name == "lag_tau":
                for j, word in _groups(line, r"tau = [^,]+, (slower|faster)").items():
                    if (word == "slower") != (v["tau"][j] > TAU):
                        out.append(f"lag_tau joint {j}: tau {v['tau'][j]:.3g} but '{word}'")
            if name == "stiction":
                es, ec = v["e_s"], np.minimum(v["e_c"], v["e_s"])
                for j, word in _groups(line, r"(no breakaway|a stuck joint breaks away)").items():
                    if (word == "no breakaway") != (es[j] <= 1.1 * ec[j]):
                        out.append(f"stiction joint {j}: e_s {es[j]:.3g}, e_c {ec[j]:.3g} but '{word}'")
            if name == "gravity_sag":
                for j, word in _groups(line, r"the link (sags|rises)").items():
                    if (word == "sags") != (v["c"][j] >= 0):
                        out.append(f"gravity_sag joint {j}: c {v['c'][j]:.3g} but '{word}'")
            if name == "camera_offset":
                o = float(v["o"][0])
                if ("earlier than their stamps" in line) != (o >= 0):
                    out.append(f"camera_offset: o {o:.3g} but the words say the other way")
            # every parameter within 1 % of the bound its fit used carries its flag
            eff = EFFECTS[name]
            if not eff.smooth:
                continue
            for p in eff.params:
                lo, hi = bounds.get((name, p.name), (p.lower, p.upper))
                x = v[p.name][:1] if eff.shared else v[p.name]
                for side, hit in (("lower", x <= lo + 0.01 * (hi - lo)), ("upper", x >= hi - 0.01 * (hi - lo))):
                    if not np.any(hit):
                        continue
                    # the bound's unit may hold parentheses itself: "(-10 mrad/(N m))"
                    m = re.search(rf"{p.name} at its {side} bound \((?:[^()]|\([^()]*\))*\)(?: on (joints? [\d, ]+))?",
                                  line)
                    if m is None:
                        out.append(f"{name}.{p.name} at its {side} bound on joints {np.flatnonzero(hit)} unflagged")
                    elif not eff.shared and _joints(m.group(1) or "") != [int(j) for j in np.flatnonzero(hit)]:
                        out.append(f"{name}.{p.name}: flag names joints {m.group(1)}, pinned {np.flatnonzero(hit)}")
    return out


def _records():
    assert RECORDS.is_file(), f"{RECORDS} is written by the bench (docs/results/README.md gives the command)"
    return [json.loads(line) for line in RECORDS.read_text().splitlines() if line.strip()]


def test_the_bench_has_every_kind_of_log():
    kinds = {r["kind"] for r in _records()}
    assert {"single", "none", "pair", "mismatch"} <= kinds


def test_no_verdict_of_the_bench_contradicts_its_numbers():
    bad = []
    for r in _records():
        for p in problems(r["verdict"], r["chosen"], r["lookalikes"]):
            bad.append((r["kind"], r["hidden"], r["seed"], p))
    assert bad == []


def test_the_check_catches_contradictions():
    from rtvla.analysis.gap.bench_gap import _record_set
    from rtvla.analysis.gap.fit import CandidateSet
    from rtvla.analysis.gap.model import ServoModel
    from rtvla.analysis.gap.report import explain_set

    nominal = ServoModel(TAU, 0.004, T_PROPRIO)
    pinned = CandidateSet(("second_order", "dead_time"),
                          nominal.with_effect("second_order", {"wn": np.full(6, 11.0), "zeta": np.full(6, 1.5)})
                          .with_effect("dead_time", {"d": np.full(6, -0.01)}), 0.0, 0.0, 0.1, 0.1, 18, True)
    rec = _record_set(pinned)
    good = explain_set(pinned, nominal)
    assert problems(good, rec, []) == []
    assert "zeta at its upper bound" in good[0] and "too long by 10 ms" in good[1]
    # the words of before (ringing at zeta 1.5), a dropped flag, a lost sign: each is caught
    wrong = [good[0].replace("over-damped", "under-damped") + " ringing at 2 Hz", good[1]]
    assert any("zeta 1.5 but the words say under-damped" in p for p in problems(wrong, rec, []))
    unflagged = [good[0].split(" **At a bound:**")[0], good[1]]
    assert any("unflagged" in p for p in problems(unflagged, rec, []))
    assert any("too long" in p for p in problems([good[0], good[1].replace("too long", "off")], rec, []))


@pytest.mark.parametrize("kind,hidden", [("single", ("second_order",)), ("pair", ("dead_time", "gravity_sag"))])
def test_fresh_bench_logs_pass_the_same_check(kind, hidden):
    from rtvla.analysis.gap.bench_gap import one_case

    r = one_case((hidden, 1, 0, 5.0, kind))
    assert problems(r["verdict"], r["chosen"], r["lookalikes"]) == []
