"""rtvla sweep --backend ray: the local pool's store and rows, on a local Ray of 2 CPUs."""

import json

import pandas as pd
import pytest

pytest.importorskip("ray", reason='Ray is not installed (pip install "rtvla[ray]")')

from rtvla.analysis.ray_backend import WALL_CLOCK_COLUMNS  # noqa: E402
from rtvla.analysis.sweep import SweepGrid, sweep  # noqa: E402
from rtvla.cli import main  # noqa: E402

GRID = dict(tasks=("fixture",), speeds=(1.0, 2.0), seeds=(3,), plant="lag", overrides="{duration: 1.0}")


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray of 2 CPUs for the module (the back-end then leaves it running)."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=200 * 1024 ** 2)
    yield
    ray.shutdown()


def same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    drop = [c for c in WALL_CLOCK_COLUMNS if c in a.columns]
    pd.testing.assert_frame_equal(a.drop(columns=drop), b.drop(columns=drop))


def test_ray_rows_are_the_local_pools_and_either_resumes_the_other(tmp_path, local_ray):
    grid = SweepGrid(**GRID)
    local = sweep(grid, tmp_path / "local", jobs=2, progress=False)
    far = sweep(grid, tmp_path / "ray", jobs=2, progress=False, backend="ray")
    assert far.n_run == local.n_run == 2
    same_rows(far.table, local.table)
    stored = {p.name: json.loads(p.read_text())["row"] for p in (tmp_path / "ray" / "episodes").glob("*.json")}
    assert sorted(stored) == sorted(p.name for p in (tmp_path / "local" / "episodes").glob("*.json"))
    # Ray resumes a local store: one episode lost, only it runs.
    victim = sorted((tmp_path / "local" / "episodes").glob("*.json"))[0]
    victim.unlink()
    again = sweep(grid, tmp_path / "local", jobs=2, progress=False, backend="ray")
    assert (again.n_run, again.n_skipped) == (1, 1)
    same_rows(again.table, local.table)
    # ... and the local pool a Ray store.
    sorted((tmp_path / "ray" / "episodes").glob("*.json"))[-1].unlink()
    back = sweep(grid, tmp_path / "ray", jobs=2, progress=False)
    assert (back.n_run, back.n_skipped) == (1, 1)
    same_rows(back.table, local.table)


def test_cli_backend_arguments(tmp_path, capsys):
    assert main(["sweep", "--task", "fixture", "--episodes", "1", "--plant", "lag", "--set", "{duration: 0.5}",
                 "--address", "127.0.0.1:1", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "an address is for backend 'ray'" in capsys.readouterr().err
