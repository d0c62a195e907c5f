"""A minimal openpi-style policy server, written with openpi-client's own
msgpack_numpy and websockets' asyncio server as openpi's
WebsocketPolicyServer is. Run in the openpi-client venv, not rtvla's.

    python openpi_style_server.py --horizon 50 --action-dim 6 --step 0.01 --goal 0.3,0.2,...

Its policy: from the observation's ``plan/q_start`` (or ``observation/state``)
move toward ``--goal`` by at most ``--step`` rad per waypoint per joint:
``actions[i] = q0 + clip(goal - q0, -i step, i step)``. It prints
``serving on ws://127.0.0.1:PORT``, then stops after one connection has
closed or ``--lifetime`` seconds, and prints ``inferences N``.
"""

import argparse
import asyncio
import time

import numpy as np
import websockets
import websockets.asyncio.server
from openpi_client import msgpack_numpy

p = argparse.ArgumentParser()
p.add_argument("--horizon", type=int, required=True)
p.add_argument("--action-dim", type=int, required=True)
p.add_argument("--step", type=float, required=True)
p.add_argument("--goal", required=True)
p.add_argument("--lifetime", type=float, default=120.0)
args = p.parse_args()
goal = np.array([float(x) for x in args.goal.split(",")])
count = 0


def infer(obs):
    q0 = np.asarray(obs.get("plan/q_start", obs["observation/state"]), dtype=np.float64)
    i = np.arange(args.horizon)[:, None]
    return {"actions": q0 + np.clip(goal - q0, -i * args.step, i * args.step)}


async def handler(ws, done):
    global count
    packer = msgpack_numpy.Packer()
    await ws.send(packer.pack({"horizon": args.horizon, "action_dim": args.action_dim}))
    try:
        while True:
            obs = msgpack_numpy.unpackb(await ws.recv())
            t = time.monotonic()
            action = infer(obs)
            action["server_timing"] = {"infer_ms": (time.monotonic() - t) * 1000}
            await ws.send(packer.pack(action))
            count += 1
    except websockets.ConnectionClosed:
        pass
    finally:
        done.set()


async def main():
    done = asyncio.Event()
    async with websockets.asyncio.server.serve(lambda ws: handler(ws, done), "127.0.0.1", 0, compression=None,
                                               max_size=None) as server:
        port = list(server.sockets)[0].getsockname()[1]
        print(f"serving on ws://127.0.0.1:{port}", flush=True)
        try:
            await asyncio.wait_for(done.wait(), args.lifetime)
        except asyncio.TimeoutError:
            pass
    print(f"inferences {count}", flush=True)


asyncio.run(main())
