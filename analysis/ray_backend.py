"""Sweep episodes as Ray tasks (``rtvla sweep --backend ray [--address ADDR]``).

The same episodes as the local pool (``rtvla.analysis.rollout.run_specs``):
each is ``rollout.run_episode(spec)`` in a Ray worker, whose row comes back to
this process and is stored there the moment it arrives, so the store, its
resumption and the rows are the local pool's (bit-identical but for the
wall-clock columns ``WALL_CLOCK_COLUMNS``). A worker is retired after
``max_tasks_per_child`` episodes (``max_calls``), as a pool worker is: Drake's
Python systems are never freed.

``address``: ``None`` starts a local Ray with ``jobs`` CPUs; otherwise an
existing cluster's (``auto``, ``HOST:6379``, ``ray://HOST:10001``), whose
nodes must have rtvla installed (the same version as here). At most ``jobs``
episodes are handed out at a time (default: the cluster's CPUs), so an
interrupt loses only the running ones.
"""

from __future__ import annotations

import sys
from typing import Callable, Iterable, Iterator

from rtvla.analysis.rollout import EpisodeSpec, RolloutError, run_episode

WALL_CLOCK_COLUMNS = ("wall_time", "realtime_factor")


def _ray():
    try:  # optional dependency (rtvla[ray]): imported only when this back-end is used
        import ray
    except ImportError:
        raise RolloutError('--backend ray needs Ray: pip install "rtvla[ray]"') from None
    return ray


def check_installed() -> None:
    """Raise ``RolloutError`` before a sweep starts if Ray is missing."""
    _ray()


def _episode(spec: EpisodeSpec) -> dict:
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")  # a worker has no display
    return run_episode(spec)


def run_specs_ray(specs: Iterable[EpisodeSpec], jobs: int | None = None, max_tasks_per_child: int = 4,
                  on_row: Callable[[EpisodeSpec, dict], None] | None = None, progress: bool = True,
                  desc: str = "episodes", done_before: int = 0,
                  address: str | None = None) -> Iterator[tuple[EpisodeSpec, dict]]:
    """``run_specs`` on Ray: yield ``(spec, row)`` as each episode finishes,
    after ``on_row``. An episode that raises stops the run: the running ones
    are waited for (and reported), then its exception is raised."""
    from tqdm import tqdm

    ray = _ray()
    todo = list(specs)
    if not todo:
        return
    started_here = not ray.is_initialized()
    if started_here:
        options = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address:
            ray.init(address=address, **options)
        else:  # a local Ray of ``jobs`` CPUs, this machine only
            ray.init(num_cpus=jobs, object_store_memory=200 * 1024 ** 2, **options)
    try:
        workers = int(jobs or ray.cluster_resources().get("CPU", 1))
        task = ray.remote(num_cpus=1, max_calls=max_tasks_per_child)(_episode)
        bar = tqdm(total=len(todo) + done_before, initial=done_before, desc=desc, unit="ep", file=sys.stderr,
                   disable=not progress, dynamic_ncols=True)
        running: dict = {}
        stop: BaseException | None = None
        n_ok = n_done = 0
        try:
            while todo or running:
                while todo and stop is None and len(running) < workers:
                    spec = todo.pop(0)
                    running[task.remote(spec)] = spec
                if not running:
                    break
                try:
                    ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
                except KeyboardInterrupt as e:
                    if isinstance(stop, KeyboardInterrupt):
                        raise
                    stop = e
                    bar.write(f"interrupted: finishing the {len(running)} running episode(s) "
                              "(Ctrl-C again to abandon them)", file=sys.stderr)
                    continue
                for ref in ready:
                    spec = running.pop(ref)
                    try:
                        row = ray.get(ref)
                    except ray.exceptions.RayTaskError as e:
                        stop = stop or e.as_instanceof_cause()
                        continue
                    n_ok += bool(row["success"])
                    n_done += 1
                    bar.set_postfix_str(f"success {n_ok}/{n_done}", refresh=False)
                    bar.update(1)
                    if on_row is not None:
                        on_row(spec, row)
                    yield spec, row
            if stop is not None:
                raise stop
        finally:
            bar.close()
            for ref in running:
                ray.cancel(ref, force=True)
    finally:
        if started_here:
            ray.shutdown()
