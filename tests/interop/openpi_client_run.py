"""Run in a venv with the published openpi-client (numpy < 2), not rtvla's.

    python openpi_client_run.py URL OBSERVATIONS.npz OUT.npz

Connects with openpi_client's WebsocketClientPolicy, reads the server's
metadata, sends each observation of OBSERVATIONS.npz (keys ``i/<key>``, in
order of ``i``; ``prompt`` is a string array) and writes the actions, the
server timing and the metadata (as JSON) into OUT.npz.
"""

import json
import sys

import numpy as np
from openpi_client import websocket_client_policy

url, obs_path, out_path = sys.argv[1:4]
data = np.load(obs_path)
count = int(data["count"])
policy = websocket_client_policy.WebsocketClientPolicy(host=url)
meta = policy.get_server_metadata()
actions, infer_ms = [], []
for i in range(count):
    obs = {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith(f"{i}/")}
    obs["prompt"] = str(data["prompt"])
    answer = policy.infer(obs)
    actions.append(np.asarray(answer["actions"]))
    infer_ms.append(float(answer["server_timing"]["infer_ms"]))
np.savez(out_path, actions=np.stack(actions), infer_ms=np.array(infer_ms), metadata=json.dumps(meta))
print(f"openpi-client: {count} inferences against {url}", flush=True)
