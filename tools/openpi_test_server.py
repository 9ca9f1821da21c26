"""A policy, world-model or critic server speaking openpi's websocket protocol, for tests.

It frames messages exactly as openpi's `WebsocketPolicyServer` does (metadata frame first, one
msgpack response per request, the traceback as a text frame then close 1011 on an error) and
encodes with the `openpi-client` package's own `msgpack_numpy`, so the Rust client is checked
against openpi's encoder rather than against itself. Every request's keys, dtypes and shapes are
appended to --log as one JSON line, with small arrays' values and larger ones' sha256.

    python tools/openpi_test_server.py --port 8765 --log requests.jsonl [--role policy|world_model|critic]
        [--horizon 10] [--dtype f4|f8] [--die-after N] [--fail-after N] [--ping-interval S] [--api-key KEY]
        [--noise SIGMA] [--truth DIR]

--die-after N kills the process while it handles request N (a server that dies mid-episode);
--fail-after N answers request N with a traceback, as openpi does when inference raises.
--ping-interval S pings every S seconds and drops a client that has not answered within S
(openpi's server runs websockets' defaults, 20 s and 20 s).
--action-dim D answers chunks of D-dimensional actions (a misconfigured server sends 6).
--api-key KEY refuses a handshake without `Authorization: Api-Key KEY` (HTTP 401), as an
openpi server behind an API key does.
Policy answers carry openpi's `server_timing` (`infer_ms`, fixed at 12.5 here).
The policy answers a slow downward motion with the gripper open; with `num_samples` it answers
K chunks (the VLAT extension) and their tracks.
The world model repeats the frames it was sent over each candidate's H steps (copy-last-frame),
with --noise SIGMA plus Gaussian noise of SIGMA grey levels (seeded by the request's number);
with --truth DIR it answers the clip's recorded future instead (`clip/episode`, `clip/frame` of
wm-eval's requests), from DIR/episode_{E}_{agentview,wrist}.npy (T x H x W x 3, as stored).
"""

import argparse
import asyncio
import hashlib
import http
import json
import os
import traceback

import numpy as np
import websockets
import websockets.asyncio.server
from websockets.frames import CloseCode
from openpi_client import msgpack_numpy


def describe(value):
    if isinstance(value, np.ndarray):
        # The values too, so two clients' requests can be compared: small arrays in full, images by digest.
        seen = {"values": value.tolist()} if value.size <= 16 else {"sha256": hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()}
        return {"dtype": value.dtype.str, "shape": list(value.shape), **seen}
    if isinstance(value, dict):
        return {k: describe(v) for k, v in value.items()}
    return {"type": type(value).__name__, "value": value if isinstance(value, (int, float, str)) else None}


def answer(args, obs, request):
    dtype = np.float32 if args.dtype == "f4" else np.float64
    if args.role == "policy":
        chunk = np.zeros((args.horizon, args.action_dim), dtype=dtype)
        chunk[:, 2] = -0.2
        chunk[:, -1] = -1.0
        k = obs.get("num_samples")
        if k is None:
            return {"actions": chunk, "server_timing": {"infer_ms": 12.5}}
        actions = np.stack([chunk] * k)
        actions[:, :, 0] = np.linspace(-0.3, 0.3, k, dtype=dtype)[:, None]
        tracks = np.zeros((k, 7, args.horizon, 2), dtype=np.float32) + 112.0
        return {"actions": actions, "tracks": {"agentview": tracks, "wrist": tracks}}
    if args.role == "world_model":
        actions = obs.get("candidates/actions")
        # K candidates of H steps: actions K x H x 7, tracks K x N x H x 2.
        k, h = (actions.shape[0], actions.shape[1]) if actions is not None else (obs["candidates/tracks/agentview"].shape[0], obs["candidates/tracks/agentview"].shape[2])
        if args.truth:
            # The recorded future of the clip asked about, as the test decoded it.
            episode, frame = int(obs["clip/episode"]), int(obs["clip/frame"])
            future = {view: np.load(os.path.join(args.truth, f"episode_{episode}_{view}.npy"))[frame + 1 : frame + 1 + h] for view in ("agentview", "wrist")}
            return {f"frames/{view}": np.repeat(f[None], k, axis=0) for view, f in future.items()}
        out = {}
        for key, image in (("frames/agentview", "observation/image"), ("frames/wrist", "observation/wrist_image")):
            frames = np.repeat(obs[image][None, None], k, axis=0).repeat(h, axis=1)
            if args.noise > 0:
                rng = np.random.default_rng(request)
                frames = np.clip(frames + rng.normal(0.0, args.noise, frames.shape), 0, 255).astype(np.uint8)
            out[key] = frames
        return out
    # critic: prefers the candidate whose agent-view frames are brightest on average, then the first.
    frames = obs["frames/agentview"]
    return {"scores": frames.reshape(frames.shape[0], -1).mean(axis=1).astype(np.float64)}


async def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--log", required=True)
    parser.add_argument("--role", default="policy", choices=["policy", "world_model", "critic"])
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--dtype", default="f8", choices=["f4", "f8"])
    parser.add_argument("--die-after", type=int, default=0)
    parser.add_argument("--fail-after", type=int, default=0)
    parser.add_argument("--ping-interval", type=float, default=20.0)
    parser.add_argument("--api-key", default=None)
    parser.add_argument("--action-dim", type=int, default=7)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--truth", default=None)
    args = parser.parse_args()
    served = 0

    async def handler(websocket):
        nonlocal served
        packer = msgpack_numpy.Packer()
        await websocket.send(packer.pack({"server": "libero-integral test server", "role": args.role}))
        while True:
            try:
                obs = msgpack_numpy.unpackb(await websocket.recv())
                served += 1
                with open(args.log, "a") as log:
                    log.write(json.dumps({"request": served, "keys": describe(obs)}) + "\n")
                if served == args.die_after:
                    os._exit(1)
                if served == args.fail_after:
                    raise RuntimeError("test server: inference failed on purpose")
                await websocket.send(packer.pack(answer(args, obs, served)))
            except websockets.ConnectionClosed:
                break
            except Exception:
                await websocket.send(traceback.format_exc())
                await websocket.close(code=CloseCode.INTERNAL_ERROR, reason="Internal server error. Traceback included in previous frame.")
                raise

    def check_key(connection, request):
        if args.api_key is not None and request.headers.get("Authorization") != f"Api-Key {args.api_key}":
            return connection.respond(http.HTTPStatus.UNAUTHORIZED, "Unauthorized\n")
        return None

    async with websockets.asyncio.server.serve(
        handler,
        "127.0.0.1",
        args.port,
        compression=None,
        max_size=None,
        ping_interval=args.ping_interval,
        ping_timeout=args.ping_interval,
        process_request=check_key,
    ) as server:
        print(f"serving on {args.port}", flush=True)
        await server.serve_forever()


if __name__ == "__main__":
    asyncio.run(main())
