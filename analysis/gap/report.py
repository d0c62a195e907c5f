"""The gap report: markdown, a PNG of the residuals before/after per joint,
and a YAML of the fitted effects (``effects.yaml``).

``effects.yaml`` is what item 5 of issue 7 will add to the scenario; this
version of ``rtvla simulate`` does **not** read it (the effects live in the
replay model ``rtvla.analysis.gap.model`` only). Beside it,
``scenario.yaml`` is the resolved scenario the gap was measured against.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rtvla.analysis.gap.fit import GapResult, residuals
from rtvla.analysis.gap.model import EFFECTS


def _fmt_params(name: str, values: dict) -> str:
    parts = []
    for p in EFFECTS[name].params:
        v = np.asarray(values[p.name]) * p.fmt_scale
        parts.append(f"{p.name} = [{', '.join(f'{x:.3g}' for x in v)}] {p.fmt_unit or p.unit}")
    return "; ".join(parts)


def effects_yaml(result: GapResult, scenario_name: str = "") -> str:
    lines = ["# Effects found by `rtvla gap` (issue 7), per joint, SI units.",
             "# NOT read by `rtvla simulate` yet: adding them to the Drake plants is the follow-up (item 5).",
             f"scenario: {scenario_name!r}", "effects:"]
    if not result.found:
        lines[-1] = "effects: []"
    for name in result.found:
        lines.append(f"  - name: {name}")
        for p in EFFECTS[name].params:
            v = np.asarray(result.final.effects[name][p.name], dtype=float)
            lines.append(f"    {p.name}: [{', '.join(repr(float(x)) for x in v)}]  # {p.unit}")
    return "\n".join(lines) + "\n"


def held_out_spans(d, t_first: float, t_last: float) -> list:
    """The held-out intervals of ``d``'s split within [t_first, t_last]."""
    if d.block <= 0:
        return [(d.t_split, t_last)]
    from rtvla.analysis.gap.fit import SPLIT_CYCLE

    out = []
    k = int(np.floor((t_first - d.origin) / d.block))
    while d.origin + k * d.block < t_last:
        if k % SPLIT_CYCLE in d.test_slots:
            out.append((d.origin + k * d.block, min(t_last, d.origin + (k + 1) * d.block)))
        k += 1
    return out


def plot(result: GapResult, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = result.data
    before = residuals(result.nominal, d)
    after = residuals(result.final, d)
    n = d.num_joints
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.7 * n + 0.6), sharex=True, squeeze=False)
    for j in range(n):
        ax = axes[j, 0]
        t = d.t_reported[j]
        ax.plot(t, before[j] * 1e3, lw=0.6, color="tab:red", label="nominal")
        ax.plot(t, after[j] * 1e3, lw=0.6, color="tab:blue", label="with effects")
        for a, b in held_out_spans(d, t[0], t[-1]):
            ax.axvspan(a, b, color="0.92", zorder=-1)
        ax.set_ylabel(f"joint {j}\nmrad")
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[0, 0].set_title("residual measured - replay (grey: held-out part); found: "
                         + (", ".join(result.found) or "no effect needed"))
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _split_text(d) -> str:
    if d.block <= 0:
        return f"Training part: before t = {d.t_split:.3f} s; held out: after."
    return (f"Split: blocks of {d.block:.2f} s from t = {d.origin:.3f} s; of every 5, blocks "
            f"{', '.join(str(s + 1) for s in d.test_slots)} are held out (grey in the figure), the rest is "
            f"the training part.")


def markdown(result: GapResult, source: str = "", scenario_name: str = "") -> str:
    nom, fin = result.table(result.nominal), result.table(result.final)
    L = [f"# Simulation-vs-measurement gap: {source}", "",
         f"Scenario `{scenario_name}`: replay model = the scenario's LagPlant-equivalent (first-order lag "
         f"tau = {result.nominal.tau * 1e3:.1f} ms at h = {result.nominal.period * 1e3:.1f} ms, reading delay "
         f"t_proprio = {result.nominal.t_proprio * 1e3:.1f} ms). The effects below are in this replay model only; "
         "`rtvla simulate` does not use them yet (issue 7, item 5).", "",
         _split_text(result.data), "",
         "## Verdict", ""]
    if result.found:
        for i, name in enumerate(result.found):
            L.append(f"{i + 1}. **{name}** -- {EFFECTS[name].describe()} Fitted: "
                     f"{_fmt_params(name, result.final.effects[name])}.")
    else:
        L.append("**No effect needed**: no candidate reduces the held-out residual by a significant part.")
    L += ["", "## Held-out residual per joint (mrad)", "",
          "| joint | RMS before | RMS after | max before | max after |", "|---|---|---|---|---|"]
    for j in range(len(nom["rms"])):
        L.append(f"| {j} | {nom['rms'][j] * 1e3:.3f} | {fin['rms'][j] * 1e3:.3f} | {nom['max'][j] * 1e3:.3f} | "
                 f"{fin['max'][j] * 1e3:.3f} |")
    shrink = 1 - fin["pooled_rms"] / nom["pooled_rms"] if nom["pooled_rms"] > 0 else 0.0
    L += [f"| all | {nom['pooled_rms'] * 1e3:.3f} | {fin['pooled_rms'] * 1e3:.3f} | | |", "",
          f"Held-out RMS shrink: {100 * shrink:.1f} %.", "", "![residuals](gap.png)", "",
          "## Rounds (candidates ranked by score = held-out RMS ratio x (1 + 0.02 per parameter))", ""]
    for i, s in enumerate(result.steps):
        L += [f"### Round {i + 1}: held-out RMS before {s.test_rms_before * 1e3:.3f} mrad; accepted: "
              f"{s.accepted.name if s.accepted else 'none'}", "",
              "| rank | effect | held-out ratio | score | train RMS (mrad) | parameters |", "|---|---|---|---|---|---|"]
        for r, f in enumerate(s.candidates):
            L.append(f"| {r + 1} | {f.name} | {f.ratio:.3f} | {f.score:.3f} | {f.train_rms * 1e3:.3f} | "
                     f"{_fmt_params(f.name, f.params)} |")
        L.append("")
    L += ["## Where and when the nominal replay disagrees (all samples)", "",
          "| joint | RMS | max | t of max | corr v | corr a | corr direction | corr gravity | RMS near reversals "
          "/ elsewhere | best shift (ms) | dominant f (Hz) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for j, c in enumerate(result.characterisation.get("joints", [])):
        L.append(f"| {j} | {c['rms'] * 1e3:.3f} | {c['max'] * 1e3:.3f} | {c['t_max']:.2f} | {c['corr_velocity']:.2f} "
                 f"| {c['corr_acceleration']:.2f} | {c['corr_direction']:.2f} | {c['corr_gravity']:.2f} | "
                 f"{c['rms_near_reversals'] * 1e3:.3f} / {c['rms_elsewhere'] * 1e3:.3f} | "
                 f"{c['best_shift'] * 1e3:.0f} | {c['dominant_frequency']:.2f} |")
    return "\n".join(L) + "\n"


def write_report(result: GapResult, out, source: str = "", scenario=None) -> dict:
    """Write ``gap.md``, ``gap.png``, ``effects.yaml`` (and ``scenario.yaml``) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    name = getattr(scenario, "name", "") if scenario is not None else ""
    paths = {"report": out / "gap.md", "figure": out / "gap.png", "effects": out / "effects.yaml"}
    plot(result, paths["figure"])
    paths["report"].write_text(markdown(result, source, name))
    paths["effects"].write_text(effects_yaml(result, name))
    if scenario is not None:
        from rtvla.diagrams.scenario import dump_scenario

        paths["scenario"] = out / "scenario.yaml"
        paths["scenario"].write_text("# The scenario the gap was measured against; the fitted effects are in "
                                     "effects.yaml (not read by `rtvla simulate` yet).\n" + dump_scenario(scenario))
    return paths
