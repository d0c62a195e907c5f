"""The gap report: ``gap.md``, ``gap.png`` and the new scenario.

- ``scenario.yaml``: the scenario the gap was measured against with the
  effects found added (``plant.effects``; a camera offset corrects
  ``delays.t_camera``), so that ``rtvla simulate --scenario DIR/scenario.yaml``
  and every later simulation use them;
- ``measured_against.yaml``: the scenario as it was;
- ``gap.md``: the verdict (each effect in words built from its fitted
  values, bound flags, look-alikes: ``verdict``) with the evidence, the
  held-out residual per joint (RMS and max) before and after **re-simulated
  in Drake** through both scenarios' plant paths (``resimulate``), the
  replay's fit, the best sets, every size's sets of the search and the
  characterisation;
- ``gap.png``: the Drake re-simulation's residuals per joint, before and after.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rtvla.analysis.gap.fit import LOOKALIKE_MARGIN, SPLIT_CYCLE, GapResult, residuals
from rtvla.analysis.gap.model import EFFECTS
from rtvla.analysis.gap.resimulate import drake_table, scenario_with_effects
from rtvla.analysis.gap.words import bound_flags, describe, equivalences, flag_text
from rtvla.analysis.plotting import save_figure
from rtvla.diagrams.scenario import dump_scenario


def _fmt_params(name: str, values: dict) -> str:
    """The parameters as the report prints them: per joint, ``[a, b, ...]``;
    a shared effect's (one value for all joints, e.g. the camera's offset) once."""
    parts = []
    for p in EFFECTS[name].params:
        v = np.ravel(np.asarray(values[p.name])) * p.fmt_scale
        if EFFECTS[name].shared:
            parts.append(f"{p.name} = {v[0]:.3g} {p.fmt_unit or p.unit}")
        else:
            parts.append(f"{p.name} = [{', '.join(f'{x:.3g}' for x in v)}] {p.fmt_unit or p.unit}")
    return "; ".join(parts)


def _pct(x: float) -> str:
    """``x`` (a percentage) to 0.1, never "-0.0"."""
    s = f"{x:.1f}"
    return "0.0" if s == "-0.0" else s


def _cut_text(ratio: float) -> str:
    """How much a candidate with held-out RMS ratio ``ratio`` cuts what remains."""
    cut = 100 * (1 - ratio)
    return "does not cut it" if float(_pct(cut)) <= 0 else f"cuts it by {_pct(cut)} %"


BEST_SETS = 8  # rows of the report's table of the best sets


def explain_set(c, nominal) -> list:
    """Each effect of the set ``c``: its words, fitted values and bound flags (one line each)."""
    L = []
    for i, name in enumerate(c.names):
        flags = bound_flags(name, c.params[name], c.bounds)
        wide = [p for (e, p) in c.widened if e == name]
        line = (f"{i + 1}. **{name}** -- {describe(name, c.params[name], nominal)} Fitted: "
                f"{_fmt_params(name, c.params[name])}.")
        if wide:
            line += (f" (The first fit ended at the search bound of {', '.join(wide)}, a search convenience: "
                     f"refitted with it widened.)")
        if flags:
            line += f" **At a bound:** {flag_text(name, flags)}."
        L.append(line)
    return L


def verdict(result: GapResult) -> list:
    """The verdict's lines: the chosen set explained, the evidence, its look-alikes, why the search stopped."""
    c = result.chosen
    if c is None:
        best = result.steps[0].candidates[0] if result.steps and result.steps[0].candidates else None
        return ["**No effect needed**: no set of effects reduces the held-out residual by a significant part"
                + (f" (the best, {best.name}, {_cut_text(best.ratio)})." if best else ".")]
    L = explain_set(c, result.nominal)
    before = result.steps[0].test_rms_before if result.steps else float("nan")
    fitted = {x.key: x for x in result.ranking}
    for s in result.steps:
        fitted.update({x.key: x for x in s.candidates if x.joint})
    without = []
    for e in c.names:
        sub = fitted.get(c.key - {e})
        if sub is not None and sub.names:
            without.append(f"without {e} ({sub.name} alone, refitted) {100 * sub.ratio:.1f} %")
        elif not (c.key - {e}):
            without.append(f"without it {100.0:.1f} %")
    L += ["", f"Evidence: with {c.name} (all its parameters fitted together) the held-out RMS is "
              f"{100 * c.ratio:.1f} % of the nominal model's ({before * 1e3:.3f} mrad)"
              + (f"; {'; '.join(without)}" if without else "") + "."]
    for alt in result.lookalikes:
        eq = equivalences(c.names, alt.names)
        L += ["", f"**Too close to call**: {alt.name} scores {alt.score:.4f} against {c.score:.4f} for {c.name}, "
                  f"within {100 * LOOKALIKE_MARGIN:.0f} %: this log cannot tell them apart well. Both are given; "
                  "`--suggest-excitation FILE` writes a command trajectory that separates them."
                  + (f" Known equivalence: {'; '.join(eq)}." if eq else ""),
              f"The alternative, {alt.name}:"] + ["   " + x for x in explain_set(alt, result.nominal)]
    last = result.steps[-1] if result.steps else None
    if last is not None and last.accepted is None and last.candidates:
        grown = [x for x in last.candidates if x.key > c.key]
        nxt = min(grown or last.candidates, key=lambda x: x.score)
        cut = 1 - nxt.test_rms / c.test_rms if c.test_rms > 0 else 0.0
        L.append("")
        L.append(f"Stopped: the best further candidate ({nxt.name}) " + (
            "would not cut what remains." if float(_pct(100 * cut)) <= 0 else
            f"would cut what remains by only {_pct(100 * cut)} %."))
    return L


def held_out_spans(d, t_first: float, t_last: float) -> list:
    """The held-out intervals of ``d``'s split within [t_first, t_last]."""
    if d.block <= 0:
        return [(d.t_split, t_last)]

    out = []
    k = int(np.floor((t_first - d.origin) / d.block))
    while d.origin + k * d.block < t_last:
        if k % SPLIT_CYCLE in d.test_slots:
            out.append((d.origin + k * d.block, min(t_last, d.origin + (k + 1) * d.block)))
        k += 1
    return out


def plot(result: GapResult, path, before=None, after=None, title: str = "") -> None:
    """Residuals per joint before/after (default: the replay's; the report
    passes Drake's), held-out blocks grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = result.data
    before = residuals(result.nominal, d) if before is None else before
    after = residuals(result.final, d) if after is None else after
    n = d.num_joints
    rows = n + (1 if d.has_camera and len(before) > n else 0)
    fig, axes = plt.subplots(rows, 1, figsize=(10, 1.7 * rows + 0.6), sharex=True, squeeze=False)
    if rows > n:  # the camera's positions, all joints in one panel
        ax = axes[n, 0]
        for j in range(n):
            t = d.t_camera[j]
            ax.plot(t, before[n + j] * 1e3, ".", ms=1.5, color="tab:red")
            ax.plot(t, after[n + j] * 1e3, ".", ms=1.5, color="tab:blue")
        for a, b in held_out_spans(d, d.t_camera[0][0], d.t_camera[0][-1]):
            ax.axvspan(a, b, color="0.92", zorder=-1)
        ax.set_ylabel("camera\nall joints\nmrad")
    for j in range(n):
        ax = axes[j, 0]
        t = d.t_reported[j]
        ax.plot(t, before[j] * 1e3, lw=0.6, color="tab:red", label="before")
        ax.plot(t, after[j] * 1e3, lw=0.6, color="tab:blue", label="with the effects")
        for a, b in held_out_spans(d, t[0], t[-1]):
            ax.axvspan(a, b, color="0.92", zorder=-1)
        ax.set_ylabel(f"joint {j}\nmrad")
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[0, 0].set_title((title or "reading residual, measured - replay") + " (grey: held out); found: "
                         + (", ".join(result.found) or "no effect needed"), fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    save_figure(fig, path, dpi=110)


def _split_text(d) -> str:
    if d.block <= 0:
        return f"Training part: before t = {d.t_split:.3f} s; held out: after."
    return (f"Split: blocks of {d.block:.2f} s from t = {d.origin:.3f} s; of every 5, blocks "
            f"{', '.join(str(s + 1) for s in d.test_slots)} are held out (grey in the figure), the rest is "
            f"the training part.")


def _table(L, nom, fin, what: str) -> None:
    L += ["| joint | RMS before | RMS after | max before | max after |"
          + (" camera RMS before | camera RMS after |" if "camera_rms" in nom else ""),
          "|---|---|---|---|---|" + ("---|---|" if "camera_rms" in nom else "")]
    for j in range(len(nom["rms"])):
        row = (f"| {j} | {nom['rms'][j] * 1e3:.3f} | {fin['rms'][j] * 1e3:.3f} | {nom['max'][j] * 1e3:.3f} | "
               f"{fin['max'][j] * 1e3:.3f} |")
        if "camera_rms" in nom:
            row += f" {nom['camera_rms'][j] * 1e3:.3f} | {fin['camera_rms'][j] * 1e3:.3f} |"
        L.append(row)
    shrink = 1 - fin["pooled_rms"] / nom["pooled_rms"] if nom["pooled_rms"] > 0 else 0.0
    L += ["", f"{what}: held-out RMS over all channels {nom['pooled_rms'] * 1e3:.3f} -> "
              f"{fin['pooled_rms'] * 1e3:.3f} mrad, shrink {_pct(100 * shrink)} %.", ""]


def markdown(result: GapResult, source: str = "", scenario_name: str = "", drake=None, new_name: str = "") -> str:
    """The report (module docstring); ``drake``: (before, after) of ``resimulate.drake_table``."""
    nom, fin = result.table(result.nominal), result.table(result.final)
    base = ", ".join(result.nominal.effects) or "none"
    L = [f"# Simulation-vs-measurement gap: {source}", "",
         f"Scenario `{scenario_name}`, measured against its plant path as the controller models it: the first-order "
         f"lag (LagPlant) tau = {result.nominal.tau * 1e3:.1f} ms at h = {result.nominal.period * 1e3:.1f} ms, "
         f"reading delay t_proprio = {result.nominal.t_proprio * 1e3:.1f} ms"
         + (f", camera t_camera = {result.data.camera_delay * 1e3:.1f} ms" if result.data.has_camera else "")
         + f"; effects it already had: {base}.", "",
         _split_text(result.data), ""]
    if result.warnings:
        L += ["## Warnings about the log", ""] + [f"- {w}" for w in result.warnings] + [""]
    L += ["## Verdict", ""] + verdict(result) + [""]
    if drake is not None:
        L += ["", f"## Re-simulated in Drake: `{scenario_name}` before, `{new_name}` (scenario.yaml) after", "",
              "The log's commands through each scenario's plant path (LagPlant"
              + (" and ServoEffects" if result.found else "") + ", the sensor's and camera's delays), the same "
              "systems `rtvla simulate` builds. Held-out residual (mrad):", ""]
        _table(L, drake[0], drake[1], "Drake")
        L += ["![residuals](gap.png)", "",
              "Use it: `rtvla simulate --scenario scenario.yaml` (from this folder).", ""]
    L += ["## The replay's fit (numpy, the model the effects were fitted in; held-out, mrad)", ""]
    _table(L, nom, fin, "Replay")
    L += ["## The best sets (jointly fitted, each effect earning its place; score = held-out RMS ratio x "
          "(1 + 0.02 per parameter))", "",
          "| rank | effects | held-out ratio | score | train RMS (mrad) | at a bound |", "|---|---|---|---|---|---|"]
    for r, c in enumerate(result.ranking[:BEST_SETS]):
        flags = "; ".join(f"{e}: {flag_text(e, fl)}" for e in c.names if (fl := bound_flags(e, c.params[e], c.bounds)))
        L.append(f"| {r + 1} | {c.name} | {c.ratio:.3f} | {c.score:.3f} | {c.train_rms * 1e3:.3f} | {flags or '-'} |")
    L += ["", "## The search (a beam over sets of effects; joint: all parameters fitted together, screened: the "
          "last effect fitted with the others held)", ""]
    for s in result.steps:
        size = len(s.candidates[0].names) if s.candidates else 0
        L += [f"### Sets of {size} effect{'s' if size > 1 else ''}: best earned: "
              f"{s.accepted.name if s.accepted else 'none'}", "",
              "| rank | effects | fit | held-out ratio | score | train RMS (mrad) | parameters |",
              "|---|---|---|---|---|---|---|"]
        for r, c in enumerate(s.candidates):
            params = "; ".join(f"{e}: {_fmt_params(e, c.params[e])}" for e in c.names)
            L.append(f"| {r + 1} | {c.name} | {'joint' if c.joint else 'screened'} | {c.ratio:.3f} | {c.score:.3f} | "
                     f"{c.train_rms * 1e3:.3f} | {params} |")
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
    """Write ``gap.md``, ``gap.png`` and, given the ``scenario`` the gap was
    measured against, ``scenario.yaml`` (with the effects) and
    ``measured_against.yaml`` into ``out`` (module docstring)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"report": out / "gap.md", "figure": out / "gap.png"}
    if scenario is None:
        plot(result, paths["figure"])
        paths["report"].write_text(markdown(result, source))
        return paths

    new = scenario_with_effects(scenario, result.final, result.data.num_joints)
    before, after = drake_table(scenario, result.data), drake_table(new, result.data)
    plot(result, paths["figure"], before["residuals"], after["residuals"],
         title="residual, measured - Drake re-simulation")
    paths["report"].write_text(markdown(result, source, scenario.name, (before, after), new.name))
    paths["scenario"] = out / "scenario.yaml"
    found = ", ".join(result.found) or "none"
    paths["scenario"].write_text(
        f"# Written by `rtvla gap` from {source}: the scenario {scenario.name!r} with the effects found ({found})\n"
        "# in its plant path (plant.effects, per joint, SI units; a camera offset is in delays.t_camera).\n"
        "# `rtvla simulate --scenario THIS_FILE` uses them.\n" + dump_scenario(new))
    paths["measured_against"] = out / "measured_against.yaml"
    paths["measured_against"].write_text("# The scenario the gap was measured against.\n" + dump_scenario(scenario))
    result.drake = (before, after)
    return paths
