"""Rollouts, resumable sweeps and their figures (rtvla.analysis.rollout, .sweep, .figures).

Episodes are kept cheap: pick_and_latch on the LagPlant at 3x fails its first
grasp at t = 1.54 s, and ``duration: 2.0`` caps every episode at 2 s.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.cycle_time_figure import cycle_time_data
from rtvla.analysis.failure_figure import failure_distribution_data, phase_bands
from rtvla.analysis.figures import reference_slice, write_figures
from rtvla.analysis.rollout import (DELAY_FIELDS, EpisodeSpec, RolloutError, build_scenario, parse_grid, read_table,
                                    rollout, run_episode)
from rtvla.analysis.sweep import EpisodeStore, SweepGrid, summary_table, sweep, tables_status
from rtvla.cli import main
from rtvla.diagrams.scenario import ScenarioError, load_scenario
from rtvla.models.tasks import get_task

SHORT = "{duration: 2.0}"
# Columns that are computer time, not simulation results.
CLOCK = ["wall_time", "realtime_factor"]


def _same_rows(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        if k in CLOCK:
            continue
        if isinstance(a[k], float) and math.isnan(a[k]):
            assert isinstance(b[k], float) and math.isnan(b[k]), k
        else:
            assert a[k] == b[k], k


@pytest.fixture(scope="module")
def rollout_dir(tmp_path_factory):
    """Two episodes through the CLI, as a user runs them."""
    out = tmp_path_factory.mktemp("rollout") / "latch3x"
    code = main(["rollout", "--task", "latch", "--speed", "3", "--episodes", "2", "--mode", "rtc", "--plant", "lag",
                 "--set", SHORT, "--jobs", "2", "--out", str(out), "--quiet"])
    assert code == 0
    return out


def test_rollout_writes_one_row_per_episode_with_the_outcome(rollout_dir, capsys):
    table = pd.read_parquet(rollout_dir / "episodes.parquet")
    assert (rollout_dir / "scenario.yaml").is_file() and "pick_and_latch" in (rollout_dir / "scenario.yaml").read_text()
    assert table["seed"].tolist() == [0, 1]
    for col in ("task", "speed", "mode", "plant", "success", "outcome", "failure_time", "failure_phase",
                "failure_kind", "failure_precise", "failure_cause", "failure_progress", "cycle_time", "progress",
                "n_chunks", "n_inferences", "wall_time", "splice_step_max", "chunk_step_max", "tracking_rms",
                "peak_velocity"):
        assert col in table.columns, col
    assert (table["task"] == "pick_and_latch").all() and (table["speed"] == 3.0).all()
    assert (table["mode"] == "rtc").all() and (table["plant"] == "lag").all()
    task = get_task("pick_and_latch")
    bands = phase_bands("pick_and_latch").set_index("phase")
    for r in table.itertuples():
        assert r.outcome == "failure" and not r.success and math.isnan(r.cycle_time)
        phase = next(p for p in task.phases if p.name == r.failure_phase)
        # kind and precise flag are the task's own, looked up by phase name
        assert r.failure_kind == phase.kind and r.failure_precise == phase.precise
        assert r.failure_phase_index == [p.name for p in task.phases].index(r.failure_phase)
        assert 0 < r.failure_time <= 2.0 and r.failure_cause
        # where it failed lies in (or one servo tick of demo time past) its phase's band
        b = bands.loc[r.failure_phase]
        assert b.start - 0.01 <= r.failure_progress <= b.end + 0.01
        assert r.n_chunks >= 1 and r.n_inferences >= r.n_chunks and r.wall_time > 0
        assert r.splice_step_max >= 0 and r.chunk_step_max > 0
    # two seeds are two different episodes
    assert table["tracking_rms"].iloc[0] != table["tracking_rms"].iloc[1]
    # the CSV holds the same table
    csv = read_table(rollout_dir / "episodes.csv")
    assert csv["failure_phase"].tolist() == table["failure_phase"].tolist()
    np.testing.assert_allclose(csv["tracking_rms"], table["tracking_rms"])


def test_same_seed_same_row_in_a_worker_and_here(rollout_dir):
    table = pd.read_parquet(rollout_dir / "episodes.parquet")
    spec = EpisodeSpec("latch", 3.0, "rtc", 1, "lag", overrides=SHORT)
    here = run_episode(spec)
    _same_rows(here, run_episode(spec))
    from_worker = table[table["seed"] == 1].iloc[0].to_dict()
    for k, v in here.items():
        if k in CLOCK:
            continue
        w = from_worker[k]
        if isinstance(v, float):
            assert (math.isnan(v) and math.isnan(w)) or v == pytest.approx(w, rel=1e-12, abs=1e-15), k
        else:
            assert v == w, k


def test_the_scenario_of_an_episode_takes_every_axis():
    base = load_scenario("latch", "{speed: {factor: 9.0}, executor: {horizon: 12}}")
    spec = EpisodeSpec("pick_and_latch", 2, "naive", 4, "lag", delay_scale=2.0,
                       grid=(("executor.trigger_remaining", "0.3"),),
                       overrides="{speed: {factor: 9.0}, executor: {horizon: 12}}")
    s = build_scenario(spec)
    assert s.task.name == "pick_and_latch" and s.speed.factor == 2.0 and s.seed == 4
    assert s.executor.mode == "naive" and s.plant.kind == "lag"
    assert s.executor.horizon == 12 and s.executor.trigger_remaining == 0.3  # overrides kept, grid applied
    for path in DELAY_FIELDS:
        group, name = path.rsplit(".", 1)
        get = lambda sc: getattr(eval("sc." + group), name)  # noqa: E731
        assert get(s) == pytest.approx(2.0 * get(base)), path
    assert s.executor.predicted_latency == base.executor.predicted_latency  # a setting, not a delay
    assert spec.key() == {"task": "pick_and_latch", "speed": 2.0, "mode": "naive", "plant": "lag",
                          "delay_scale": 2.0, "seed": 4, "executor.trigger_remaining": 0.3}
    # the key does not depend on how a value was spelled
    assert EpisodeSpec("latch", 2.0, "naive", 4, "lag", 2, (("executor.trigger_remaining", 0.3),)).key_id() \
        == spec.key_id()


def test_bad_input_names_the_value():
    with pytest.raises(RolloutError, match="unknown task 'nope'"):
        EpisodeSpec("nope", 1.0)
    with pytest.raises(RolloutError, match="unknown mode 'fast'"):
        EpisodeSpec("latch", 1.0, "fast")
    for bad in (0, -1.0, float("nan")):
        with pytest.raises(RolloutError, match="speed must be"):
            EpisodeSpec("latch", bad)
    with pytest.raises(RolloutError, match="episodes must be an integer >= 1, got 0"):
        rollout("latch", 1.0, episodes=0)
    with pytest.raises(RolloutError, match="unknown grid field 'executor.horizn'"):
        parse_grid("executor.horizn=1,2")
    with pytest.raises(RolloutError, match="unknown grid field 'nothing.here'"):
        SweepGrid(tasks=("latch",), speeds=(1,), fields=(("nothing.here", (1,)),))
    with pytest.raises(RolloutError, match="'executor.horizon': value 'ten' is not an integer"):
        parse_grid("executor.horizon=10,ten")
    with pytest.raises(RolloutError, match="'policy.latency' is a group: name one of its fields .*policy.latency.mean"):
        parse_grid("policy.latency=0.1")
    with pytest.raises(RolloutError, match="speed.factor' has its own axis"):
        parse_grid("speed.factor=1,2")
    with pytest.raises(RolloutError, match="unknown mode 'slow'"):
        SweepGrid(tasks=("latch",), speeds=(1,), modes=("rtc", "slow"))
    # a value the scenario refuses is named by the scenario's own check
    with pytest.raises(ScenarioError, match="scenario.executor.horizon"):
        build_scenario(EpisodeSpec("latch", 1.0, grid=(("executor.horizon", 0),)))


@pytest.mark.parametrize("argv, message", [
    (["rollout", "--task", "nope", "--speed", "1"], "unknown task 'nope'"),
    (["rollout", "--task", "latch", "--speed", "1", "--mode", "fast"], "unknown mode 'fast'"),
    (["rollout", "--task", "latch", "--speed", "0"], "speed must be a finite number > 0, got 0.0"),
    (["rollout", "--task", "latch", "--speed", "1", "--episodes", "0"], "episodes must be an integer >= 1, got 0"),
    (["sweep", "--task", "latch", "--grid", "executor.nope=1,2"], "unknown grid field 'executor.nope'"),
    (["sweep", "--task", "latch", "--speeds", "1,-2"], "speed must be a finite number > 0, got '-2'"),
    (["sweep", "--task", "latch", "--episodes", "0"], "episodes must be an integer >= 1, got 0"),
    (["sweep", "--task", "latch", "--jobs", "0"], "jobs must be an integer >= 1, got 0"),
    (["sweep", "--task", "latch", "--seeds", "0,x"], "--seeds: 'x' is not an integer"),
    (["rollout", "--task", "latch", "--speed", "1", "--jobs", "0"], "jobs must be an integer >= 1, got 0"),
    # before, each of these ran: 10 seeds, seed 1 counted twice, --episodes ignored, the empty item dropped
    (["rollout", "--task", "latch", "--speed", "1", "--seeds", ""], "--seeds has no values: ''"),
    (["rollout", "--task", "latch", "--speed", "1", "--seeds", "1,1"], "--seeds: seed 1 is given twice"),
    (["rollout", "--task", "latch", "--speed", "1", "--seeds", "0-3,2"], "--seeds: seed 2 is given twice"),
    (["rollout", "--task", "latch", "--speed", "1", "--seeds", "5-3"], "--seeds: the range '5-3' is empty"),
    (["rollout", "--task", "latch", "--speed", "1", "--seeds", "0-x"], "--seeds: '0-x' is not an integer or a range"),
    # evaluate reads its seeds with the same parser (it counted a repeated seed twice, and dropped empty items)
    (["evaluate", "--task", "latch", "--conditions", "uniform:1", "--seeds", "0-2,2"], "--seeds: seed 2 is given twice"),
    (["evaluate", "--task", "latch", "--conditions", "uniform:1", "--seeds", "0,,1"], "--seeds: an empty item"),
    (["rollout", "--task", "latch", "--speed", "1", "--seeds", "1", "--episodes", "3"],
     "give --episodes or --seeds, not both"),
    (["sweep", "--task", "latch", "--speeds", "1,,2"], "--speeds: an empty item in '1,,2'"),
    # the rows would have named latch while shirt folding ran; the axis would have overridden the 2
    (["rollout", "--task", "latch", "--speed", "1", "--set", "{task: {name: shirt_folding}}"],
     "--set sets 'task.name', which has its own axis: use the task argument"),
    (["sweep", "--task", "latch", "--set", "{speed: {factor: 2}}"],
     "--set sets 'speed.factor', which has its own axis: use the speed argument"),
])
def test_the_cli_refuses_bad_input_with_exit_code_2(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert main(argv + ["--out", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_stopped_sweep_resumes_without_redoing_or_losing_episodes(tmp_path):
    out = tmp_path / "sweep"
    grid = SweepGrid(tasks=("latch",), speeds=(3.0,), modes=("rtc", "sync"), seeds=(0, 1, 2), plant="lag",
                     overrides=SHORT)
    first = sweep(grid, out, jobs=2, progress=False)
    assert (first.n_total, first.n_run, first.n_skipped) == (6, 6, 0)
    files = sorted((out / "episodes").glob("*.json"))
    assert len(files) == 6 and len(first.table) == 6
    assert set(first.table["mode"]) == {"rtc", "sync"} and sorted(set(first.table["seed"])) == [0, 1, 2]
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 2 and (summary["episodes"] == 3).all()

    # Stop it "halfway": two episodes never finished, one file cut mid-write.
    for f in files[:2]:
        f.unlink()
    text = files[2].read_text()
    files[2].write_text(text[: len(text) // 2])
    kept = {f: (f.stat().st_mtime_ns, f.read_bytes()) for f in files[3:]}

    second = sweep(grid, out, jobs=2, progress=False)
    assert (second.n_run, second.n_skipped, second.n_broken, second.missing) == (3, 3, 1, 0)
    for f, (mtime, content) in kept.items():  # the finished episodes were not run again
        assert f.stat().st_mtime_ns == mtime and f.read_bytes() == content
    assert sorted(p.name for p in (out / "episodes").glob("*.json")) == [f.name for f in files]
    json.loads(files[2].read_text())  # redone and whole again
    a, b = first.table.drop(columns=CLOCK), second.table.drop(columns=CLOCK)
    pd.testing.assert_frame_equal(a, b)  # same seeds, same numbers: nothing lost, nothing changed
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet").drop(columns=CLOCK), b)

    third = sweep(grid, out, jobs=2, progress=False, figures=True)
    assert (third.n_run, third.n_skipped) == (0, 6)
    # the figures take the rtc episodes (the preferred of the two modes)
    assert third.figure_error == "" and third.paths["cycle_times"].stat().st_size > 10_000
    assert (out / "figures" / "failure_distribution_pick_and_latch.png").is_file()
    with pytest.raises(RolloutError, match="made with overrides"):
        EpisodeStore(out, "{duration: 3.0}")


def test_the_sweep_command_resumes_the_same_grid(tmp_path, capsys):
    """The CLI spelling of a grid keys its episodes like the library's: a
    rerun of a finished sweep runs nothing (so no worker starts)."""
    out = tmp_path / "sweep"
    grid = SweepGrid(tasks=("latch",), speeds=(3.0,), seeds=(0, 1), plant="lag", overrides=SHORT)
    store = EpisodeStore(out, SHORT)
    for spec in grid.specs():  # a finished sweep's store, without simulating
        store.put(spec, {**spec.key(), "success": False, "outcome": "failure", "failure_phase": "grasp_piece0",
                         "failure_kind": "grasp", "failure_precise": True, "failure_cause": "tolerance missed",
                         "failure_progress": 0.08, "cycle_time": float("nan")})
    argv = ["sweep", "--task", "pick_and_latch", "--speeds", "3.0", "--modes", "rtc", "--seeds", "0,1",
            "--plant", "lag", "--set", SHORT, "--out", str(out), "--quiet"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "2 episodes in the grid: 0 run now, 2 already in the store" in printed
    summary = pd.read_csv(out / "summary.csv")
    assert summary[["episodes", "successes", "top_failure_phase"]].values.tolist() == [[2, 0, "grasp_piece0"]]
    assert (out / "scenarios" / "pick_and_latch_3.0_rtc_lag_1.0.yaml").is_file()
    assert main(argv[:-3] + ["--set", "{duration: 3.0}", "--out", str(out), "--quiet"]) == 2
    assert "made with overrides" in capsys.readouterr().err


def _table() -> pd.DataFrame:
    """A hand-made episode table of pick_and_latch at 1x, 2x, 3x (and a naive-mode row to be cut away)."""
    task = get_task("pick_and_latch")
    bands = phase_bands(task.name).set_index("phase")
    rows = []

    def add(speed, cycle=None, phase=None, mode="rtc"):
        b = bands.loc[phase] if phase else None
        rows.append({"task": task.name, "speed": speed, "mode": mode, "plant": "lag", "delay_scale": 1.0,
                     "seed": len(rows), "success": cycle is not None,
                     "outcome": "success" if cycle is not None else "failure",
                     "cycle_time": cycle if cycle is not None else float("nan"),
                     "failure_phase": phase or "", "failure_kind": b.kind if phase else "",
                     "failure_precise": bool(b.precise) if phase else False,
                     "failure_cause": "tolerance missed" if phase else "",
                     "failure_progress": (b.start + b.end) / 2 if phase else float("nan")})

    for c in (50.0, 51.0, 52.0, 53.0):
        add(1.0, c)
    for c in (26.0, 27.0, 28.0):
        add(2.0, c)
    add(2.0, phase="place_piece0")
    add(3.0, 19.0)
    add(3.0, phase="grasp_piece0")
    add(3.0, phase="grasp_piece0")
    add(3.0, phase="press_latch")
    add(3.0, 10.0, mode="naive")
    return pd.DataFrame(rows)


def test_figure_data_is_computed_from_the_table():
    rows, chosen = reference_slice(_table())
    assert chosen["mode"] == "rtc" and len(rows) == 12  # the naive row is cut away
    per_phase, failures = failure_distribution_data(rows, "latch", speeds=(1, 2, 3))
    n_phases = len(get_task("pick_and_latch").phases)
    assert len(per_phase) == 3 * n_phases
    at3 = per_phase[per_phase["speed"] == 3.0].set_index("phase")
    assert at3.loc["grasp_piece0", "failures"] == 2 and at3.loc["grasp_piece0", "rate"] == 0.5
    assert at3.loc["press_latch", "failures"] == 1 and at3.loc["press_latch", "kind"] == "contact"
    assert at3["failures"].sum() == 3 and (at3["episodes"] == 4).all()
    assert per_phase.loc[per_phase["speed"] == 1.0, "failures"].sum() == 0
    assert len(failures) == 4 and set(failures["speed"]) == {2.0, 3.0}

    data = cycle_time_data(rows, min_success=0.7).iloc[0]
    task = get_task("pick_and_latch")
    assert data["demo"] == task.demo_time and data["human"] == task.human_time
    assert data["vla_1x"] == 51.5 and data["success_rate_1x"] == 1.0
    # 3x is faster but succeeds 1 in 4: below 0.7, so 2x is the best speed
    assert data["best_speed"] == 2.0 and data["vla_best"] == 27.0 and data["success_rate_best"] == 0.75
    loose = cycle_time_data(rows, min_success=0.2).iloc[0]
    assert loose["best_speed"] == 3.0 and loose["vla_best"] == 19.0


def test_figures_are_written_and_an_ambiguous_table_is_refused(tmp_path, capsys):
    paths = write_figures(_table(), tmp_path / "figs", min_success=0.7)
    for name in ("failure_distribution_pick_and_latch", "cycle_times"):
        data = paths[name].read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    assert pd.read_csv(paths["cycle_times_csv"])["best_speed"].tolist() == [2.0]
    # at the default 0.8, 2x (3 of 4) is not good enough either: 1x is the best
    assert pd.read_csv(write_figures(_table(), tmp_path / "f2")["cycle_times_csv"])["best_speed"].tolist() == [1.0]
    two_plants = pd.concat([_table(), _table().assign(plant="arm")])
    with pytest.raises(RolloutError, match="several values of plant"):
        reference_slice(two_plants)
    table_file = tmp_path / "t.parquet"
    two_plants.to_parquet(table_file)
    assert main(["figures", str(table_file), "--out", str(tmp_path / "cli")]) == 2
    assert "--where plant=VALUE" in capsys.readouterr().err
    assert main(["figures", str(table_file), "--out", str(tmp_path / "cli"), "--where", "plant=arm"]) == 0
    assert (tmp_path / "cli" / "cycle_times.png").stat().st_size > 10_000
    # --speeds: each must be a number the table has (before: 'abc' was a traceback, 5 drew 1, 2, 3 silently)
    base = ["figures", str(table_file), "--out", str(tmp_path / "cli"), "--where", "plant=arm"]
    speeds = ", ".join(f"{v:g}" for v in sorted(two_plants["speed"].unique()))
    assert main(base + ["--speeds", "abc"]) == 2
    assert "--speeds: 'abc' is not a number" in capsys.readouterr().err
    assert main(base + ["--speeds", "1,5"]) == 2
    assert f"--speeds: the table has no episode at speed 5 (its speeds: {speeds})" in capsys.readouterr().err


def test_read_table_says_what_is_wrong_with_a_file_that_is_no_episode_table(tmp_path):
    with pytest.raises(RolloutError, match="does not exist"):
        read_table(tmp_path / "missing.parquet")
    with pytest.raises(RolloutError, match="holds no episodes.parquet or episodes.csv"):
        read_table(tmp_path)
    with pytest.raises(RolloutError, match="must be .parquet or .csv"):
        (tmp_path / "t.txt").write_text("x")
        read_table(tmp_path / "t.txt")
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("a,b\n1,2\n1,2,3,4\n")
    with pytest.raises(RolloutError, match="ragged.csv' cannot be read as csv: .*Expected 2 fields"):
        read_table(ragged)
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"junk")
    with pytest.raises(RolloutError, match="junk.parquet' cannot be read as parquet"):
        read_table(junk)
    other = tmp_path / "other.csv"
    other.write_text("task,speed\nlatch,1\n")
    with pytest.raises(RolloutError, match=r"lacks the column\(s\) \['success', 'outcome'\]"):
        read_table(other)


def test_the_store_keeps_a_row_with_non_finite_figures_as_null(tmp_path):
    # Before, an infinite figure made put() raise (strict JSON), losing the episode.
    grid = SweepGrid(tasks=("latch",), speeds=(3.0,), seeds=(0,), plant="lag", overrides=SHORT)
    store = EpisodeStore(tmp_path / "sweep", SHORT)
    spec = next(iter(grid.specs()))
    path = store.put(spec, {**spec.key(), "success": np.bool_(True), "n": np.int64(3), "cycle_time": np.float64(2.5),
                            "ratio": float("inf"), "lag": float("nan"), "per_joint": [1.0, float("nan")]})
    row = json.loads(path.read_text())["row"]
    assert row["ratio"] is None and row["lag"] is None and row["per_joint"] == [1.0, None]
    assert row["success"] is True and row["n"] == 3 and row["cycle_time"] == 2.5
    assert store.load()[path.stem]["cycle_time"] == 2.5


def test_the_store_takes_the_same_overrides_however_they_are_written(tmp_path):
    EpisodeStore(tmp_path, "{duration: 3}")
    EpisodeStore(tmp_path, "{duration:  3.0}")  # the same value: the sweep resumes
    with pytest.raises(RolloutError, match="made with overrides '{duration: 3}'"):
        EpisodeStore(tmp_path, "{duration: 4}")


def _stop(spec):
    raise RuntimeError(f"stopped at seed {spec.seed}")


def _finished_row(spec):
    return {**spec.key(), "success": False, "outcome": "failure", "failure_phase": "grasp_piece0",
            "failure_kind": "grasp", "failure_precise": True, "failure_cause": "tolerance missed",
            "failure_progress": 0.08, "cycle_time": float("nan")}


def test_an_unfinished_sweep_says_so_and_its_figures_warn(tmp_path, capsys):
    # Before, the tables of an interrupted sweep were written from the episodes
    # finished so far without a word, and `rtvla figures` drew from them.
    out = tmp_path / "sweep"
    grid = SweepGrid(tasks=("latch",), speeds=(3.0,), seeds=(0, 1), plant="lag", overrides=SHORT)
    store = EpisodeStore(out, SHORT)
    first, second = grid.specs()
    store.put(first, _finished_row(first))
    with pytest.raises(RuntimeError, match="stopped at seed 1"):
        sweep(grid, out, jobs=1, progress=False, worker=_stop)
    assert "the tables hold 1 of the grid's 2 episodes" in capsys.readouterr().err
    assert tables_status(out)["complete"] is False and len(pd.read_parquet(out / "episodes.parquet")) == 1
    main(["figures", str(out), "--out", str(tmp_path / "figures")])
    assert "holds 1 of its sweep's 2 episodes" in capsys.readouterr().err

    store.put(second, _finished_row(second))  # finished: the tables say so, no warning
    sweep(grid, out, jobs=1, progress=False)
    assert "warning" not in capsys.readouterr().err and tables_status(out)["complete"] is True

    other = SweepGrid(tasks=("latch",), speeds=(2.0,), seeds=(0,), plant="lag", overrides=SHORT)
    store.put(other.specs()[0], _finished_row(other.specs()[0]))
    sweep(other, out, jobs=1, progress=False)  # another grid in the same folder replaces the tables: said
    assert "tables were written by another grid" in capsys.readouterr().err


def test_the_summary_sums_each_grid_points_limit_violations_and_does_not_invent_them():
    def row(speed, success, violations):
        return {"speed": speed, "success": success, "outcome": "success" if success else "failure",
                "cycle_time": 20.0 if success else float("nan"), "failure_precise": not success,
                "failure_progress": float("nan") if success else 0.5, "completed": success,
                "failure_phase": "" if success else "grasp_piece0", "failure_cause": "" if success else "tolerance missed",
                "episode_time": 20.0 if success else float("nan"), "limit_violations": violations}
    table = pd.DataFrame([row(1.0, True, 0), row(1.0, False, 3), row(2.0, True, 4), row(2.0, True, 5)])
    summary = summary_table(table, ["speed"])
    assert summary["limit_violations"].tolist() == [3, 9]
    older = summary_table(table.drop(columns="limit_violations"), ["speed"])  # a store from before the column
    assert older["limit_violations"].isna().all()
    partly = table.astype({"limit_violations": float})
    partly.loc[0, "limit_violations"] = float("nan")
    assert math.isnan(summary_table(partly, ["speed"])["limit_violations"].iloc[0])
