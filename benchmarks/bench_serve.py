"""Load test of the sub-goal service on loopback: requests/s, p50 / p99 latency, errors (target >= 200/s for 60 s).

Starts ``kgnav serve`` in its own process, then ``--clients`` threads in this one post 128 × 128 label maps
(HSPNav's local map, base64 uint8, ~22 KB a request) to ``/v1/subgoal`` over keep-alive connections for
``--seconds``; a second phase mixes in malformed bodies (one in four) and checks that every valid request
still succeeds. The policy behind it is the trivial target-or-frontier one (the floor), or with
``--checkpoint RUN`` a trained HSPNav Q-network (``kgnav train hspnav``), then each request also carries a
200 × 200 global map for the object graph and the local map is the network's M × M.
Run: ``python benchmarks/bench_serve.py [--seconds 60] [--checkpoint RUN] [--workers N] [--max-batch 1 16]``
(several ``--max-batch`` values run one after another and print side by side: batching off and on).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time

import numpy as np

from kgnav.errors import ServiceError
from kgnav.serve import Client, encode_map
from kgnav.serve.local import free_port


def local_maps(n: int, rng: np.random.Generator, unknown: int, side: int = 128) -> list[np.ndarray]:
    """Plausible maps: unknown around, a seen floor patch, a wall and a few objects."""
    out = []
    for _ in range(n):
        m = np.full((side, side), unknown, np.uint8)
        r0, c0 = rng.integers(side // 6, (2 * side) // 5, 2)
        w = side // 2
        m[r0 : r0 + w, c0 : c0 + w] = 0
        m[r0, c0 : c0 + w] = 1
        for _ in range(4):
            r, c = rng.integers(r0, r0 + w - 5, 2)
            m[r : r + 4, c : c + 4] = rng.integers(2, unknown)
        out.append(m)
    return out


def hammer(
    url: str, seconds: float, clients: int, bad_share: float, seed: int, unknown: int, side: int, with_global: bool
) -> dict[str, float]:
    """``clients`` threads posting for ``seconds``; malformed bodies at ``bad_share``."""
    rng = np.random.default_rng(seed)
    maps = local_maps(16, rng, unknown, side)
    worlds = local_maps(16, rng, unknown, 200)
    bodies = []
    for m, w in zip(maps, worlds, strict=True):
        body = {
            "local_map": encode_map(m),
            "target": "table",
            "pose": {"x": 1.0, "y": 2.0, "theta": 0.3},
            "resolution": 0.05,
        }
        if with_global:
            body.update(global_map=encode_map(w), global_origin={"x": -4.0, "y": -3.0})
        bodies.append(json.dumps(body).encode())
    bad = [
        b"{not json",
        json.dumps({"local_map": {"data": "AA==", "shape": [3, 3], "dtype": "uint8"}}).encode(),
        json.dumps({"local_map": encode_map(maps[0]), "target": "piano", "pose": {}, "resolution": 0}).encode(),
    ]
    latencies: list[list[float]] = [[] for _ in range(clients)]
    errors = [0] * clients
    refused = [0] * clients
    stop = time.perf_counter() + seconds

    def work(k: int) -> None:
        c = Client(url)
        r = np.random.default_rng([seed, k])
        i = 0
        while time.perf_counter() < stop:
            malformed = r.random() < bad_share
            body = bad[i % len(bad)] if malformed else bodies[i % len(bodies)]
            i += 1
            t0 = time.perf_counter()
            try:
                c.request("POST", "/v1/subgoal", body)
                if malformed:
                    errors[k] += 1  # a malformed body accepted
                else:
                    latencies[k].append(time.perf_counter() - t0)
            except ServiceError as err:
                if malformed and err.status == 422:
                    refused[k] += 1
                else:
                    errors[k] += 1
            except OSError:
                errors[k] += 1

    t0 = time.perf_counter()
    threads = [threading.Thread(target=work, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    lat = sorted(x for per in latencies for x in per)
    return {
        "valid": len(lat),
        "refused": sum(refused),
        "errors": sum(errors),
        "seconds": wall,
        "rps": (len(lat) + sum(refused)) / wall,
        "valid_rps": len(lat) / wall,
        "p50_ms": 1e3 * statistics.median(lat) if lat else float("nan"),
        "p99_ms": 1e3 * lat[int(0.99 * (len(lat) - 1))] if lat else float("nan"),
    }


def serve_and_hammer(args: argparse.Namespace, max_batch: int) -> list[tuple[str, dict[str, float]]]:
    """Start ``kgnav serve`` with ``--max-batch max_batch``, run both phases, stop it."""
    port = free_port()
    extra = ["--checkpoint", args.checkpoint] if args.checkpoint else []
    extra += ["--workers", str(args.workers), "--max-batch", str(max_batch)]
    server = subprocess.Popen(
        [sys.executable, "-m", "kgnav.cli", "serve", "--port", str(port), *extra],
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    url = f"http://127.0.0.1:{port}"
    try:
        client = Client(url)
        for _ in range(600):  # a checkpoint takes a few seconds to load
            try:
                client.health()
                break
            except OSError:
                time.sleep(0.1)
        version = client.version()
        unknown, glob = version["unknown"], bool(args.checkpoint)
        side = int(version["map_size"] or 128)
        print(
            f"service {version['model']} at {url}, {args.workers} server process(es), --max-batch {max_batch}; "
            f"{args.clients} client threads, {args.seconds:.0f} s a phase; "
            f"{side} x {side} local maps{' and 200 x 200 global maps' if glob else ''}",
            flush=True,
        )
        hammer(url, 3.0, args.clients, 0.0, 2, unknown, side, glob)  # warm-up, untimed: every worker up
        rows = [
            (f"valid only, batch {max_batch}", hammer(url, args.seconds, args.clients, 0.0, 0, unknown, side, glob)),
            (f"1 in 4 bad, batch {max_batch}", hammer(url, args.seconds, args.clients, 0.25, 1, unknown, side, glob)),
        ]
        batching = client.version()["batching"]
        if batching:
            print(
                f"  one worker's batches: {batching['requests'] / max(batching['batches'], 1):.1f} requests on average"
            )
        alive = client.health()["status"] == "ok"
        return [(name, {**r, "alive": float(alive)}) for name, r in rows]
    finally:
        server.terminate()
        server.wait(timeout=10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--checkpoint", help="a `kgnav train hspnav` run to serve")
    parser.add_argument("--workers", type=int, default=1, help="server processes (`kgnav serve --workers`)")
    parser.add_argument(
        "--max-batch", type=int, nargs="+", default=[16], help="`kgnav serve --max-batch` values, side by side (1 16)"
    )
    args = parser.parse_args()
    rows = [row for b in args.max_batch for row in serve_and_hammer(args, b)]
    print(f"{'phase':>22}  {'req/s':>7}  {'valid/s':>7}  {'p50 ms':>6}  {'p99 ms':>6}  {'refused':>7}  errors")
    for name, r in rows:
        print(
            f"{name:>22}  {r['rps']:7.0f}  {r['valid_rps']:7.0f}  {r['p50_ms']:6.2f}  {r['p99_ms']:6.2f}  "
            f"{r['refused']:7.0f}  {r['errors']:.0f}"
        )
    for b in args.max_batch:
        mine = [r for name, r in rows if name.endswith(f"batch {b}")]
        ok = all(r["errors"] == 0 and r["rps"] >= 200 and r["p99_ms"] <= 100 and r["alive"] for r in mine)
        print(f"--max-batch {b}: >= 200 requests/s, p99 <= 100 ms, 0 errors, alive after: {'yes' if ok else 'NO'}")


if __name__ == "__main__":
    main()
