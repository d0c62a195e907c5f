"""Run in a venv with the published openpi-client (numpy < 2), not rtvla's.

    python client_run.py URL OBSERVATIONS.npz OUT.npz [--image SIZE] [--repeat K]

Connects with openpi_client's WebsocketClientPolicy, reads the server's
metadata, sends each observation of OBSERVATIONS.npz (keys ``<i>/<key>``, in
order of ``i``; ``prompt`` a string) K times over (default 1), with a seeded
SIZE x SIZE x 3 uint8 ``observation/image`` added if asked, and writes into
OUT.npz the actions (of the first pass), the server's ``infer_ms``, the
wall-clock round trip of each ``infer`` call (ms) and the metadata as JSON.
"""

import argparse
import json
import time

import numpy as np
from openpi_client import websocket_client_policy

p = argparse.ArgumentParser()
p.add_argument("url")
p.add_argument("observations")
p.add_argument("out")
p.add_argument("--image", type=int, default=0)
p.add_argument("--repeat", type=int, default=1)
args = p.parse_args()
data = np.load(args.observations)
count = int(data["count"])
stream = []
for i in range(count):
    obs = {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith(f"{i}/")}
    obs["prompt"] = str(data["prompt"])
    stream.append(obs)
rng = np.random.default_rng(0)
policy = websocket_client_policy.WebsocketClientPolicy(host=args.url)
meta = policy.get_server_metadata()
actions, infer_ms, round_trip_ms = [], [], []
for k in range(args.repeat):
    for obs in stream:
        if args.image:
            obs = dict(obs, **{"observation/image": rng.integers(0, 256, (args.image, args.image, 3), dtype=np.uint8)})
        t = time.perf_counter()
        answer = policy.infer(obs)
        round_trip_ms.append((time.perf_counter() - t) * 1e3)
        if k == 0:
            actions.append(np.asarray(answer["actions"]))
        infer_ms.append(float(answer["server_timing"]["infer_ms"]))
np.savez(args.out, actions=np.stack(actions), infer_ms=np.array(infer_ms), round_trip_ms=np.array(round_trip_ms),
         metadata=json.dumps(meta))
print(f"openpi-client: {len(round_trip_ms)} inferences against {args.url}", flush=True)
