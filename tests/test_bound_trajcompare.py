"""The before/after post-processing figure: the uniform squeeze of a run's path."""

import json

import numpy as np
import pandas as pd

from rtvla.analysis.bound.figures import uniform_squeeze_of_run
from rtvla.analysis.bound.trajcompare import main
from rtvla.diagrams.closed_loop import run
from rtvla.diagrams.logs import save_episode
from rtvla.diagrams.scenario import load_scenario


def test_uniform_squeeze_keeps_the_path_and_spreads_it_evenly_over_the_time():
    h = 0.004
    t = np.arange(0, 2.0, h)
    s = np.where(t < 1.0, 3.0 * t, 3.0 + 1.0 * (t - 1.0))  # fast, then slow: 4 demo s in 2 s
    log = pd.DataFrame({"time": t, "executor.s": s})
    for i in range(2):
        log[f"executor.reference[{i}]"] = np.sin(s + i)
    tq, q = uniform_squeeze_of_run(log, h)
    assert abs(tq[-1] - (t[-1] - t[0])) < h
    # Uniform: demonstration time advances at one rate, (4 - 0) / 2 s.
    s_of_t = s[0] + (s[-1] - s[0]) * tq / tq[-1]
    assert np.allclose(q[:, 0], np.sin(s_of_t), atol=1e-3)
    assert np.allclose(q[:, 1], np.sin(s_of_t + 1), atol=1e-3)


def test_script_on_a_run(tmp_path, capsys):
    s = load_scenario("shirt", "{duration: 4.0, plant: {kind: lag}, retimer: {method: accel_sqp}, "
                      "command: {kind: mpc}, speed: {factor: 1.5, transit_factor: 3.0}}")
    save_episode(run(s), tmp_path / "run")
    assert main([str(tmp_path / "run"), "--out", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").stat().st_size > 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(out["peak"]) == {"before", "after"} and out["duration"] > 3.9
