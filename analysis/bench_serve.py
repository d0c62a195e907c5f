"""Round trip of ``rtvla serve`` with the published openpi-client on loopback.

    python3 -m rtvla.analysis.bench_serve [--count 200] [--repeat 1] [--image 224]

Starts ``rtvla serve --scenario fixture`` (the surrogate VLA) on 127.0.0.1,
and in openpi-client's own venv (``rtvla.analysis.openpi_env``) runs its
``WebsocketClientPolicy`` over a stream of ``--count`` surrogate observations
(``observation_stream``), once as they are and once with a 224 x 224 x 3
uint8 ``observation/image`` added to each (the surrogate ignores it: what it
costs is transport and decoding). Beside it, the same model called in this
process on the same stream (a local call), and the same call plus the
codec's pack and unpack of both messages.

Table: median and p99 (ms) per inference of the local call (after a short
sleep, as a served call: see ``local_calls``), local call + codec, the round trip (client's wall clock around ``infer``), the server's
``infer_ms`` and the protocol's overhead (round trip - server infer_ms).
Last line, JSON: ``{"count", "local_ms": {"median", "p99"}, "codec_ms",
"small": {"round_trip_ms", "server_infer_ms", "overhead_ms"}, "image224": {...},
"load_1min", "openblas_threads"}``, each ``{"median", "p99"}``.

Run it as ``OPENBLAS_NUM_THREADS=1 python3 -m rtvla.analysis.bench_serve``
(the server inherits it): the surrogate's matrices are tiny, and on a busy
machine OpenBLAS's thread pool can make a call several times slower than
the work it does (``docs/results/serve_roundtrip.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rtvla.analysis import openpi_env
from rtvla.diagrams.chunk_models import initial_q, local_chunk_model, prompt
from rtvla.diagrams.scenario import load_scenario
from rtvla.models.openpi_codec import packb, unpackb
from rtvla.models.tasks import get_task


def observation_stream(s, count: int = 50, advance: int = 10):
    """``count`` observations of an episode-like stream for ``s``'s surrogate
    (the first before any frame; each next one where the previous chunk is
    ``advance`` waypoints on, with a fresh frame), and the chunk a fresh
    in-process model answers each with, in order."""
    model = local_chunk_model(s)
    task = get_task(s.task.name)
    objects = task.sample_objects(s.seed)
    world = np.concatenate([objects[o] for o in task.object_names])
    q, s_start, stream, expected = initial_q(s), 0.0, [], []
    for i in range(count):
        obs = {"observation/state": q.copy(), "plan/s_start": np.float64(s_start), "plan/q_start": q.copy()}
        frame = None if i == 0 else np.concatenate([q, world])
        if frame is not None:
            obs["observation/frame"] = frame
        chunk = model.make_chunk(s_start, q, frame, np.concatenate([[np.nan], q]))
        stream.append(obs)
        expected.append(chunk)
        q, s_start = chunk[advance].copy(), s_start + advance * s.policy.dt_demo
    return stream, np.stack(expected)


def save_stream(stream, s, path) -> None:
    """The npz ``openpi_scripts/client_run.py`` reads."""
    arrays = {f"{i}/{k}": v for i, obs in enumerate(stream) for k, v in obs.items()}
    np.savez(path, count=len(stream), prompt=prompt(s), **arrays)


def stats(ms) -> dict:
    ms = np.asarray(ms, float)
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}


def local_calls(s, stream, codec: bool, image: int = 0) -> list:
    """ms per in-process call of a fresh model on ``stream`` (with the codec's
    pack + unpack of the observation and the answer if ``codec``).

    Each call follows a 2 ms sleep, as a served call follows the wait for
    its request: a loop of back-to-back calls is a CPU-bound process, which
    a busy machine's scheduler time-slices, while a process waking from a
    wait runs its short burst at once -- on a loaded machine the two differ
    several-fold for the same work."""
    model = local_chunk_model(s)
    rng = np.random.default_rng(0)
    out = []
    for obs in stream:
        time.sleep(0.002)
        if image:
            obs = dict(obs, **{"observation/image": rng.integers(0, 256, (image, image, 3), dtype=np.uint8)})
        t = time.perf_counter()
        if codec:
            obs = unpackb(packb(obs))
        frame = obs.get("observation/frame")
        a = model.make_chunk(float(obs["plan/s_start"]), obs["plan/q_start"], frame,
                             np.concatenate([[np.nan], obs["observation/state"]]))
        if codec:
            unpackb(packb({"actions": a, "server_timing": {"infer_ms": 0.0}}))
        out.append((time.perf_counter() - t) * 1e3)
    return out


def served_calls(py, stream_path, out_path, image: int, repeat: int) -> dict:
    server = subprocess.Popen([sys.executable, "-m", "rtvla.cli", "serve", "--scenario", "fixture", "--port", "0",
                               "--max-connections", "1", "--lifetime", "1800"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = server.stdout.readline()
        if "ws://" not in line:
            raise RuntimeError(f"rtvla serve did not start: {line!r}")
        url = "ws://" + line.split("ws://")[1].split()[0]
        cmd = [str(py), str(openpi_env.SCRIPTS / "client_run.py"), url, str(stream_path), str(out_path),
               "--repeat", str(repeat)] + (["--image", str(image)] if image else [])
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
        if r.returncode:
            raise RuntimeError(f"openpi client failed: {r.stderr[-2000:]}")
        server.wait(timeout=60)
    finally:
        if server.poll() is None:
            server.kill()
    d = np.load(out_path)
    rt, infer = d["round_trip_ms"], d["infer_ms"]
    return {"round_trip_ms": stats(rt), "server_infer_ms": stats(infer), "overhead_ms": stats(rt - infer)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--count", type=int, default=200, help="observations in the stream (default 200)")
    p.add_argument("--repeat", type=int, default=1, help="passes over the stream per client (default 1)")
    p.add_argument("--image", type=int, default=224, help="side of the image observation (default 224)")
    args = p.parse_args(argv)
    s = load_scenario("fixture")
    stream, _ = observation_stream(s, args.count)
    py = openpi_env.python()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "obs.npz"
        save_stream(stream, s, path)
        local = local_calls(s, stream * args.repeat, codec=False)
        codec = local_calls(s, stream * args.repeat, codec=True)
        small = served_calls(py, path, Path(tmp) / "small.npz", 0, args.repeat)
        big = served_calls(py, path, Path(tmp) / "image.npz", args.image, args.repeat)
    n = args.count * args.repeat
    print(f"rtvla serve + openpi-client {openpi_env.VERSION} on loopback, surrogate VLA (fixture), {n} inferences "
          f"each; ms per inference (median / p99)")
    print(f"{'':<34}{'median':>10}{'p99':>10}")
    rows = [("local call (in process)", stats(local)), ("local call + codec both ways", stats(codec))]
    for name, r in (("small observation", small), (f"+ {args.image}x{args.image}x3 image", big)):
        rows += [(f"{name}: round trip", r["round_trip_ms"]), (f"{name}: server infer_ms", r["server_infer_ms"]),
                 (f"{name}: protocol overhead", r["overhead_ms"])]
    for name, st in rows:
        print(f"{name:<34}{st['median']:>10.3f}{st['p99']:>10.3f}")
    print(json.dumps({"count": n, "local_ms": stats(local), "codec_ms": stats(codec), "small": small,
                      f"image{args.image}": big, "load_1min": os.getloadavg()[0],
                      "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
