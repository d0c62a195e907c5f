"""The gap replay model: equal to LagPlant, ProprioSensor's reading convention, the effects library."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from _stage_diagram import stage_diagram
from rtvla.analysis.gap.model import EFFECTS, ServoModel, read_grid, simulate_grid
from rtvla.systems.plant.lag_plant import add_lag_plant


def test_replay_equals_lag_plant_exactly():
    n, h, tau, K = 3, 0.004, 0.15, 200
    rng = np.random.default_rng(1)
    y = np.cumsum(rng.normal(0, 0.01, (K, n)), axis=0)
    q0 = np.array([0.1, -0.2, 0.3])
    plant, _ = stage_diagram(add_lag_plant, n, tau=tau, period=h, initial_q=q0)
    sim = Simulator(plant)
    ctx = sim.get_mutable_context()
    port = plant.get_input_port(0)
    q_drake = np.empty((K + 1, n))
    for k in range(K):
        q_drake[k] = plant.GetOutputPort("q").Eval(ctx)  # the value a logger sees at t_k
        port.FixValue(ctx, y[k])
        sim.AdvanceTo((k + 1) * h)
    q_drake[K] = plant.GetOutputPort("q").Eval(ctx)
    q_replay = simulate_grid(ServoModel(tau, h, 0.05), y, q0)
    assert np.array_equal(q_drake, q_replay)


def test_reading_holds_q_t_minus_t_proprio():
    # A reading stamped t holds q[ceil((t - t_proprio) / h)] (ProprioSensor with a LagPlant: 50 ms = 12.5 h
    # -> 12 steps back); before t0 the rest pose.
    grid = np.arange(20.0)
    stamps = 0.004 * np.arange(20)
    r = read_grid(grid, 0.0, 0.004, stamps, 0.05)
    assert np.array_equal(r, np.maximum(np.arange(20) - 12, 0).astype(float))
    # a fractional delay blends the neighbouring whole-step delays
    r2 = read_grid(grid, 0.0, 0.004, stamps[15:], 0.05, extra=0.004 * 0.25)
    assert np.allclose(r2, np.arange(15, 20) - 12.25)


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_effect_declares_params_and_cause(name):
    eff = EFFECTS[name]
    assert eff.name == name and eff.stage in ("dynamics", "output", "reading", "camera")
    assert len((eff.__doc__ or "").split()) > 12  # says what physical cause it models
    for p in eff.params:
        assert p.unit and p.lower <= p.init <= p.upper
        assert all(p.lower <= s <= p.upper for s in p.starts)


def test_second_order_filter_equals_step_loop():
    m = ServoModel(0.15, 0.004, 0.05).with_effect("second_order", {"wn": np.full(2, 14.0), "zeta": np.full(2, 0.5)})
    y = np.zeros((400, 2))
    y[50:] = [1.0, -0.5]
    a = simulate_grid(m, y, np.zeros(2))
    b = simulate_grid(m.with_effect("velocity_saturation", {"vmax": np.full(2, 1e3)}), y, np.zeros(2))
    assert np.max(np.abs(a - b)) < 1e-12
    assert a[:, 0].max() > 1.1  # under-damped: it overshoots


def test_effects_change_the_replay_as_their_cause_says():
    h = 0.004
    base = ServoModel(0.15, h, 0.05)
    t = h * np.arange(1000)
    y = np.column_stack([np.sin(2 * math.pi * 0.5 * t)])
    q_nom = simulate_grid(base, y, np.zeros(1))
    v = simulate_grid(base.with_effect("velocity_saturation", {"vmax": [0.5]}), y, np.zeros(1))
    assert np.max(np.abs(np.diff(v[:, 0]))) <= 0.5 * h + 1e-12
    bl = simulate_grid(base.with_effect("backlash", {"b": [0.02]}), y, np.zeros(1))
    assert np.max(np.abs(bl - q_nom)) <= 0.01 + 1e-12
    cf = simulate_grid(base.with_effect("coulomb_friction", {"e_c": [0.01]}), y, np.zeros(1))
    assert 0.002 < np.max(np.abs(cf - q_nom)) <= 0.011


@pytest.mark.parametrize("name", ["velocity_saturation", "acceleration_saturation", "coulomb_friction",
                                  "stiction", "backlash", "second_order", "lag_tau"])
def test_a_scalar_parameter_acts_on_every_joint(name):
    from rtvla.analysis.gap.synthetic import MAGNITUDES

    n = 3
    y = 0.5 * np.sin(np.linspace(0.0, 6.0, 800))[:, None] * np.array([1.0, -0.7, 0.3])
    values = MAGNITUDES[name][1]
    scalar = ServoModel(0.15, 0.004, 0.05).with_effect(name, values)
    per_joint = ServoModel(0.15, 0.004, 0.05).with_effect(name, {k: np.full(n, v) for k, v in values.items()})
    q = simulate_grid(scalar, y, np.zeros(n))
    assert np.array_equal(q, simulate_grid(per_joint, y, np.zeros(n)))
    assert not np.array_equal(q, simulate_grid(ServoModel(0.15, 0.004, 0.05), y, np.zeros(n)))


def _numba_cache_dir(tmp_path, **env) -> str:
    """numba's cache folder in a fresh interpreter that imports the replay model."""
    import os
    import subprocess
    import sys

    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    code = "import rtvla.analysis.gap.model, numba.core.config as c; print(c.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, cwd=tmp_path,
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_compiled_kernels_cache_outside_the_package(tmp_path):
    # Kept in the user's cache folder: numba's default, beside the source, is
    # inside site-packages for a regular install, and `pip uninstall` would
    # leave it there as a folder that shadows a later editable install.
    assert _numba_cache_dir(tmp_path, XDG_CACHE_HOME=str(tmp_path)) == str(tmp_path / "rtvla" / "numba")
    # A folder the user chose is kept.
    mine = tmp_path / "mine"
    assert _numba_cache_dir(tmp_path, NUMBA_CACHE_DIR=str(mine)) == str(mine)
    # Where the cache folder cannot be made, numba's own default is left alone.
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert _numba_cache_dir(tmp_path, XDG_CACHE_HOME=str(blocker)) == ""
