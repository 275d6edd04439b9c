"""The sub-goal service: HSPNav's client-server deployment (Sec. III-C, Fig. 2 (b)) over HTTP, without ROS.

HSPNav's robot-side client sends the completed local map, the global map and the target; the server
answers the next sub-goal as a pixel of the local map, which the client turns into a world point by
eqs. 5-6 for its own navigation stack. Here the server does that conversion too (with atan2, see
:func:`~kgnav.graph.semantic_map.subgoal_point`) and answers both:

- ``POST /v1/subgoal`` ``{local_map, global_map?, global_origin?, target, pose: {x, y, theta}, resolution,
  step?}`` →
  ``{pixel: [row, col], x, y, beta, q, reason, model, version}``;
- ``POST /v1/next_viewpoint`` ``{positions, edges, current, goal?, visited?}`` → the next node towards
  ``goal`` on the shortest path, or towards the nearest unvisited node (exploration) without one;
- ``GET /v1/health`` (with the answering process's pid), ``GET /v1/version`` (the categories the maps' ids
  mean, the model, the limits).

Every malformed request gets **422** with a message naming the field (``local_map.shape: ...``), a body
that is not ``application/json`` **415**, a body above the limit (8 MiB) **413**, and an unexpected
failure **500**: the server keeps serving. ``GET /openapi.json`` describes every body
(:mod:`kgnav.serve.schemas`). Decoding, checking and deciding run in worker threads, never on the event
loop, so a large global map does not hold up the requests behind it; a policy whose decisions batch (the
trained network) answers concurrent requests with one forward pass (:class:`~kgnav.serve.batching.MicroBatcher`).
A ROS node is a thin adapter: it calls :class:`kgnav.serve.Client` with the maps it builds and hands
``x, y`` to ``move_base``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version
from typing import Any

import anyio.to_thread
import numpy as np
import scipy.sparse as sp
from fastapi import FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from scipy.sparse.csgraph import dijkstra

from kgnav.envs.objectnav import SUBGOAL_STEP
from kgnav.goals import GOALS
from kgnav.graph.semantic_map import subgoal_point
from kgnav.planners.subgoal import SubgoalPolicy, TargetOrFrontier

from .batching import MicroBatcher
from .maps import MapError, decode_map
from .schemas import add_schemas

__all__ = ["BODY_LIMIT", "DEFAULT_CATEGORIES", "VERSION", "app_from_env", "create_app"]

BODY_LIMIT = 8 * 1024 * 1024
"""Largest request body (bytes); a larger one is answered 413."""
DEFAULT_CATEGORIES = ("floor", "wall", *GOALS, "other object")
"""Category ids of the trivial policy's maps: floor, wall, HSPNav's 7 goal categories, everything else."""
MAX_NODES = 20_000
MAX_BATCH, BATCH_WAIT = 16, 0.002
"""Defaults of dynamic batching: at most 16 requests in one forward pass, waiting at most 2 ms for them."""
try:
    VERSION = _version("kgnav")
except PackageNotFoundError:  # a source tree on PYTHONPATH
    VERSION = "0+unknown"


class _Refused(Exception):
    def __init__(self, status: int, detail: str) -> None:
        self.status, self.detail = status, detail


def _number(body: dict[str, Any], field: str, *, positive: bool = False, default: float | None = None) -> float:
    value = body.get(field.split(".")[-1], default)
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:  # an integer of hundreds of digits
        number = math.nan
    if not math.isfinite(number):
        shown = repr(value) if len(repr(value)) <= 40 else f"{repr(value)[:20]}... ({len(repr(value))} characters)"
        raise _Refused(422, f"{field}: {shown}; a finite number")
    if positive and number <= 0:
        raise _Refused(422, f"{field}: {value!r}; a positive number")
    return number


def _json(raw: bytes) -> dict[str, Any]:
    try:
        body = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise _Refused(422, "body: not JSON; send an application/json object") from None
    except RecursionError:  # e.g. 100k nested arrays
        raise _Refused(422, "body: JSON nested too deep; the service's bodies nest at most 3 levels") from None
    if not isinstance(body, dict):
        raise _Refused(422, "body: expected a JSON object")
    return body


def _index(value: object, field: str, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n:
        raise _Refused(422, f"{field}: {value!r}; a node index in [0, {n})")
    return value


def create_app(
    policy: SubgoalPolicy | None = None,
    categories: Sequence[str] = DEFAULT_CATEGORIES,
    body_limit: int = BODY_LIMIT,
    max_batch: int = MAX_BATCH,
    batch_wait: float = BATCH_WAIT,
) -> FastAPI:
    """The service; ``policy`` picks sub-goals (:class:`~kgnav.planners.subgoal.TargetOrFrontier` by default).

    Args:
        policy: The sub-goal policy; one with ``prepare`` and ``choose_prepared``
            (:class:`~kgnav.planners.subgoal.BatchedSubgoalPolicy`) answers concurrent requests in batches.
        categories: What the maps' category ids mean (the unknown id is their count).
        body_limit: Largest request body (bytes).
        max_batch: Most requests in one batched decision.
        batch_wait: Seconds a request waits for others to batch with (0: only those already waiting).
    """
    chooser: SubgoalPolicy = policy or TargetOrFrontier(floor=list(categories).index("floor"))
    names = list(categories)
    index = {name: k for k, name in enumerate(names)}
    unknown = len(names)
    app = FastAPI(title="kgnav sub-goal service", version=VERSION)
    batcher = (
        MicroBatcher(chooser.choose_prepared, max_batch, batch_wait)
        if hasattr(chooser, "prepare") and hasattr(chooser, "choose_prepared")
        else None
    )

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = add_schemas(get_openapi(title=app.title, version=app.version, routes=app.routes))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]

    async def body_of(request: Request) -> bytes:
        media = request.headers.get("content-type")
        kind = (media or "").split(";")[0].strip().lower()
        if kind != "application/json" and not kind.endswith("+json"):
            raise _Refused(415, f"content-type: {media or 'missing'}; send the body as application/json")
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > body_limit:
            raise _Refused(413, f"body of {length} bytes; at most {body_limit}")
        chunks, size = [], 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > body_limit:
                raise _Refused(413, f"body above {body_limit} bytes")
            chunks.append(chunk)
        return b"".join(chunks)

    @app.exception_handler(_Refused)
    async def refused(_: Request, err: _Refused) -> JSONResponse:
        return JSONResponse({"detail": err.detail}, status_code=err.status)

    @app.exception_handler(Exception)
    async def failed(_: Request, err: Exception) -> JSONResponse:  # the server keeps serving
        return JSONResponse({"detail": f"internal error: {type(err).__name__}"}, status_code=500)

    @app.get("/v1/health")
    async def health() -> dict[str, Any]:
        return {"status": "ok", "pid": os.getpid()}  # which process answered (``kgnav serve --workers``)

    @app.get("/v1/version")
    async def version() -> dict[str, Any]:
        return {
            "version": VERSION,
            "model": chooser.name,
            "categories": names,
            "unknown": unknown,
            "body_limit": body_limit,
            "step": SUBGOAL_STEP,
            "map_size": getattr(chooser, "map_size", None),
            "batching": None
            if batcher is None
            else {
                "max_batch": batcher.max_batch,
                "wait_ms": batcher.max_wait * 1000,
                "batches": batcher.batches,
                "requests": batcher.items,
                "largest": batcher.largest,
            },
        }

    def read_subgoal(raw: bytes) -> tuple[dict[str, Any], Any]:
        """A ``/v1/subgoal`` body checked: its numbers, and the policy's input (or its choice, unbatched)."""
        body = _json(raw)
        global_map = None
        try:
            labels = decode_map(body.get("local_map"), "local_map", unknown)
            if body.get("global_map") is not None:
                global_map = decode_map(body["global_map"], "global_map", unknown, square=False)
        except MapError as err:
            raise _Refused(422, str(err)) from None
        origin = (0.0, 0.0)
        if body.get("global_origin") is not None:
            place = body["global_origin"]
            if not isinstance(place, dict):
                raise _Refused(422, "global_origin: expected {x, y}")
            origin = (_number(place, "global_origin.x"), _number(place, "global_origin.y"))
        target = body.get("target")
        if not isinstance(target, str) or target not in index:
            shown = repr(target) if len(repr(target)) <= 40 else f"{repr(target)[:20]}..."
            raise _Refused(422, f"target: {shown}; one of {', '.join(names)}")
        pose = body.get("pose")
        if not isinstance(pose, dict):
            raise _Refused(422, "pose: expected {x, y, theta}")
        x, y, theta = (_number(pose, f"pose.{k}") for k in ("x", "y", "theta"))
        resolution = _number(body, "resolution", positive=True)
        step = _number(body, "step", positive=True, default=SUBGOAL_STEP)
        at = {"m": labels.shape[0], "pose": (x, y, theta), "step": step}
        decide = chooser.prepare if batcher is not None else chooser.choose  # type: ignore[attr-defined]
        try:
            out = decide(
                labels, index[target], unknown, resolution, global_map=global_map, pose=(x, y, theta), origin=origin
            )
        except ValueError as err:  # the policy refuses this input (e.g. a map of another size)
            raise _Refused(422, str(err)) from None
        return at, out

    @app.post("/v1/subgoal")
    async def subgoal(request: Request) -> dict[str, Any]:
        at, out = await anyio.to_thread.run_sync(read_subgoal, await body_of(request))
        choice = await batcher(out) if batcher is not None else out
        m, (x, y, theta) = at["m"], at["pose"]
        if (choice.row, choice.col) == (m // 2, m // 2):  # the centre pixel: no move
            gx, gy, beta = x, y, theta
        else:
            gx, gy, beta = subgoal_point((x, y, theta), choice.row, choice.col, m, at["step"])
        return {
            "pixel": [choice.row, choice.col],
            "x": gx,
            "y": gy,
            "beta": beta,
            "q": choice.q,
            "reason": choice.reason,
            "model": chooser.name,
            "version": VERSION,
        }

    @app.post("/v1/next_viewpoint")
    async def next_viewpoint(request: Request) -> dict[str, Any]:
        return await anyio.to_thread.run_sync(shortest, await body_of(request))

    def shortest(raw: bytes) -> dict[str, Any]:
        """A ``/v1/next_viewpoint`` answer: Dijkstra over the posted graph."""
        body = _json(raw)
        positions = body.get("positions")
        try:
            pos = np.asarray(positions, dtype=np.float64)
        except (TypeError, ValueError):
            raise _Refused(422, "positions: expected [[x, y] or [x, y, z], ...] numbers") from None
        if pos.ndim != 2 or pos.shape[1] not in (2, 3) or not 1 <= len(pos) <= MAX_NODES:
            raise _Refused(422, f"positions: shape {list(pos.shape)}; [n, 2] or [n, 3] with 1 <= n <= {MAX_NODES}")
        if not np.isfinite(pos).all():
            raise _Refused(422, "positions: NaN or infinite coordinates")
        n = len(pos)
        pairs = body.get("edges", [])
        ok = isinstance(pairs, list) and all(
            isinstance(e, list) and len(e) == 2 and type(e[0]) is int and type(e[1]) is int for e in pairs
        )
        if not ok:  # 1.5, 1e30 or true: no node index (never truncated to one)
            raise _Refused(422, "edges: expected [[i, j], ...] integer node indices")
        if not all(0 <= i < n and 0 <= j < n for i, j in pairs):
            raise _Refused(422, f"edges: an index outside [0, {n})")
        edges = np.asarray(pairs, np.int64).reshape(-1, 2)
        current = _index(body.get("current"), "current", n)
        goal = body.get("goal")
        goal_index = None if goal is None else _index(goal, "goal", n)
        visited = body.get("visited", [])
        if not isinstance(visited, list):
            raise _Refused(422, "visited: expected a list of node indices")
        seen = {_index(v, "visited[]", n) for v in visited} | {current}
        length = np.linalg.norm(pos[edges[:, 0]] - pos[edges[:, 1]], axis=1) if edges.size else np.zeros(0)
        graph = sp.coo_matrix((np.maximum(length, 1e-9), (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=current, return_predecessors=True)
        if goal_index is None:
            options = [k for k in np.argsort(dist).tolist() if k not in seen and math.isfinite(dist[k])]
            if not options:
                return {"next": current, "path": [current], "distance": 0.0, "reason": "explored"}
            goal_index, reason = options[0], "nearest unvisited"
        else:
            reason = "shortest path"
        if not math.isfinite(dist[goal_index]):
            raise _Refused(422, f"goal: node {goal_index} is not reachable from {current}")
        path = [goal_index]
        while path[-1] != current:
            path.append(int(pred[path[-1]]))
        path.reverse()
        return {
            "next": path[1] if len(path) > 1 else current,
            "path": path,
            "distance": float(dist[goal_index]),
            "reason": reason,
        }

    return app


ENV_CHECKPOINT, ENV_DEVICE, ENV_BODY_LIMIT = "KGNAV_SERVE_CHECKPOINT", "KGNAV_SERVE_DEVICE", "KGNAV_SERVE_BODY_LIMIT"
ENV_ALLOW_PARTIAL = "KGNAV_SERVE_ALLOW_PARTIAL"
ENV_MAX_BATCH, ENV_BATCH_WAIT = "KGNAV_SERVE_MAX_BATCH", "KGNAV_SERVE_BATCH_WAIT"
"""The settings :func:`app_from_env` reads: ``kgnav serve --workers N`` passes its options to its worker
processes through them (uvicorn starts each worker from an import string, not from an app object)."""


def app_from_env() -> FastAPI:
    """The service as ``kgnav serve`` configures it, from the environment.

    Reads :data:`ENV_CHECKPOINT` (a run; unset: the trivial policy), :data:`ENV_DEVICE` (default ``cpu``)
    :data:`ENV_BODY_LIMIT` (default :data:`BODY_LIMIT`), :data:`ENV_ALLOW_PARTIAL` (``1``: serve a run that
    has not finished its budget), :data:`ENV_MAX_BATCH` and :data:`ENV_BATCH_WAIT` (seconds; defaults
    :data:`MAX_BATCH`, :data:`BATCH_WAIT`). uvicorn's factory for ``kgnav serve
    --workers N``: every worker process builds its own app (and loads its own copy of the network).
    """
    limit = int(os.environ.get(ENV_BODY_LIMIT, BODY_LIMIT))
    checkpoint = os.environ.get(ENV_CHECKPOINT)
    if not checkpoint:
        return create_app(body_limit=limit)
    from kgnav.systems.hspnav.agent import HSPNavSubgoalPolicy

    policy = HSPNavSubgoalPolicy(
        checkpoint, device=os.environ.get(ENV_DEVICE, "cpu"), allow_partial=os.environ.get(ENV_ALLOW_PARTIAL) == "1"
    )
    max_batch = int(os.environ.get(ENV_MAX_BATCH, MAX_BATCH))
    wait = float(os.environ.get(ENV_BATCH_WAIT, BATCH_WAIT))
    return create_app(policy, policy.categories.names, limit, max_batch, wait)
