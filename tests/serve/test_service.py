"""The sub-goal service on a real loopback server: answers, 422 naming the field, 413, fuzzing, graphs."""

from __future__ import annotations

import contextlib
import json
import math
import os
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the service needs FastAPI: pip install 'kgnav[serve]'")
pytest.importorskip("uvicorn", reason="the service needs uvicorn: pip install 'kgnav[serve]'")

from kgnav.errors import ServiceError
from kgnav.graph.semantic_map import subgoal_point
from kgnav.serve import Client, encode_map
from kgnav.serve.app import DEFAULT_CATEGORIES, create_app
from kgnav.serve.local import serving

UNKNOWN = len(DEFAULT_CATEGORIES)
TABLE = DEFAULT_CATEGORIES.index("table")


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with _serving(create_app(body_limit=256 * 1024)) as c:
        yield c


@contextlib.contextmanager
def _serving(app: object) -> Iterator[Client]:
    """``app`` on a free loopback port in a thread, and a client of it."""
    with serving(app) as url:
        yield Client(url)


def _room() -> np.ndarray:
    m = np.full((64, 64), UNKNOWN, np.uint8)
    m[20:44, 20:44] = 0  # seen floor around the robot
    return m


def test_health_version_and_a_target_in_view(client: Client) -> None:
    assert client.health() == {"status": "ok", "pid": os.getpid()}  # served from a thread of this process
    v = client.version()
    assert v["categories"] == list(DEFAULT_CATEGORIES) and v["unknown"] == UNKNOWN
    m = _room()
    m[25, 40] = TABLE
    pose = (1.0, -2.0, 0.7)
    a = client.subgoal(m, "table", pose, 0.05)
    assert a["pixel"] == [25, 40] and a["reason"] == "target"
    x, y, beta = subgoal_point(pose, 25, 40, 64, 0.25)
    assert math.isclose(a["x"], x) and math.isclose(a["y"], y) and math.isclose(a["beta"], beta)
    assert math.isclose(math.hypot(a["x"] - 1.0, a["y"] + 2.0), 0.25)
    far = client.subgoal(m, "table", pose, 0.05, step=0.5)  # the authors' simulator's step
    assert math.isclose(math.hypot(far["x"] - 1.0, far["y"] + 2.0), 0.5)


def test_frontier_when_the_target_is_unseen_and_channels_work(client: Client) -> None:
    m = _room()
    a = client.subgoal(m, "sofa", (0.0, 0.0, 0.0), 0.05)
    row, col = a["pixel"]
    assert a["reason"] == "frontier" and m[row, col] == UNKNOWN
    channels = np.zeros((UNKNOWN + 1, 64, 64), np.float32)
    channels[m.astype(np.int64), np.arange(64)[:, None], np.arange(64)[None, :]] = 1.0
    b = client.subgoal(channels, "sofa", (0.0, 0.0, 0.0), 0.05)
    assert b["pixel"] == a["pixel"]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda b: b["local_map"].update(shape=[64, 32]), "local_map.shape"),
        (lambda b: b["local_map"].update(dtype="float64"), "local_map.dtype"),
        (lambda b: b["local_map"].update(data="***"), "local_map.data"),
        (lambda b: b["local_map"].update(data=encode_map(np.full((64, 64), 99, np.uint8))["data"]), "local_map.data"),
        (
            lambda b: b.update(local_map=encode_map(np.full((UNKNOWN + 1, 64, 64), np.nan, np.float32))),
            "local_map.data",
        ),
        (lambda b: b.update(target="piano"), "target"),
        (lambda b: b.update(resolution=0), "resolution"),
        (lambda b: b.update(resolution="fine"), "resolution"),
        (lambda b: b["pose"].pop("theta"), "pose.theta"),
        (lambda b: b.update(pose=[0, 0, 0]), "pose"),
        (lambda b: b.update(global_map={"data": "", "shape": [2], "dtype": "uint8"}), "global_map.shape"),
    ],
)
def test_a_malformed_request_gets_422_naming_the_field(client: Client, change, field) -> None:  # type: ignore[no-untyped-def]
    body = {
        "local_map": encode_map(_room()),
        "target": "table",
        "pose": {"x": 0, "y": 0, "theta": 0},
        "resolution": 0.05,
    }
    change(body)
    with pytest.raises(ServiceError) as err:
        client.request("POST", "/v1/subgoal", json.dumps(body).encode())
    assert err.value.status == 422 and err.value.detail.startswith(field)


def test_not_json_and_too_large(client: Client) -> None:
    with pytest.raises(ServiceError, match="422: body: not JSON"):
        client.request("POST", "/v1/subgoal", b"{nope")
    big = encode_map(np.zeros((512, 512), np.uint8))  # 350 KB of base64 over the test server's 256 KiB
    with pytest.raises(ServiceError) as err:
        client.request("POST", "/v1/subgoal", json.dumps({"local_map": big}).encode())
    assert err.value.status == 413


def test_fuzzed_bodies_never_stop_valid_requests(client: Client) -> None:
    rng = np.random.default_rng(0)
    valid = {
        "local_map": encode_map(_room()),
        "target": "bed",
        "pose": {"x": 0, "y": 0, "theta": 0},
        "resolution": 0.05,
    }
    text = json.dumps(valid)
    statuses: list[int] = []
    good: list[bool] = []

    def fuzz() -> None:
        c = Client(f"http://{client.host}:{client.port}")
        for _ in range(60):
            kind = rng.integers(3)
            if kind == 0:
                body = rng.bytes(int(rng.integers(1, 400)))
            elif kind == 1:  # a valid body with bytes flipped
                raw = bytearray(text.encode())
                for i in rng.integers(0, len(raw), 5):
                    raw[i] = int(rng.integers(32, 127))
                body = bytes(raw)
            else:  # valid JSON, wrong types in random fields
                b = json.loads(text)
                key = ["local_map", "target", "pose", "resolution"][int(rng.integers(4))]
                b[key] = [None, 3.5, "x", {"a": 1}, [1, 2]][int(rng.integers(5))]
                body = json.dumps(b).encode()
            try:
                c.request("POST", "/v1/subgoal", body)
                statuses.append(200)
            except ServiceError as err:
                statuses.append(err.status)

    def steady() -> None:
        c = Client(f"http://{client.host}:{client.port}")
        for _ in range(60):
            good.append(c.subgoal(_room(), "bed", (0, 0, 0), 0.05)["reason"] == "frontier")

    threads = [threading.Thread(target=fuzz), threading.Thread(target=fuzz), threading.Thread(target=steady)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(good) == 60 and all(good)
    assert set(statuses) <= {200, 422} and statuses.count(422) > 60  # refused, never a 500
    assert client.health() == {"status": "ok", "pid": os.getpid()}  # served from a thread of this process


def test_next_viewpoint_follows_the_shortest_path_or_explores(client: Client) -> None:
    pos = [[0, 0], [1, 0], [2, 0], [1, 1], [5, 5]]
    edges = [[0, 1], [1, 2], [0, 3], [3, 2]]
    a = client.next_viewpoint(pos, edges, current=0, goal=2)
    assert a["path"] == [0, 1, 2] and a["next"] == 1 and math.isclose(a["distance"], 2.0)
    b = client.next_viewpoint(pos, edges, current=0, visited=[1])
    assert b["reason"] == "nearest unvisited" and b["next"] == 3
    with pytest.raises(ServiceError, match="422: goal: node 4 is not reachable"):
        client.next_viewpoint(pos, edges, current=0, goal=4)
    with pytest.raises(ServiceError, match="422: current"):
        client.next_viewpoint(pos, edges, current=9)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny ``kgnav train hspnav`` run (32 x 32 Q-map): the contract test's (:func:`hspnav.probe.tiny_run`)."""
    from kgnav.systems.hspnav.probe import tiny_run

    return Path(tiny_run(tmp_path_factory.mktemp("hspnav")))


@pytest.fixture(scope="module")
def trained(trained_run: Path) -> Iterator[tuple[Client, list[str]]]:
    from kgnav.systems.hspnav.agent import HSPNavSubgoalPolicy

    policy = HSPNavSubgoalPolicy(str(trained_run))
    with _serving(create_app(policy, categories=policy.categories.names)) as c:
        yield c, list(policy.categories.names)


def test_the_trained_model_behind_the_service(trained) -> None:  # type: ignore[no-untyped-def]
    client, names = trained
    v = client.version()
    assert v["model"] == "hspnav" and v["categories"] == names
    k = len(names)
    local = np.full((32, 32), k, np.uint8)
    local[10:22, 10:22] = 0
    world = np.full((80, 80), k, np.uint8)
    world[20:40, 20:40] = names.index("bed")
    body = {
        "local_map": encode_map(local),
        "global_map": encode_map(world),
        "global_origin": {"x": -2.0, "y": -2.0},
        "target": "bed",
        "pose": {"x": 0.0, "y": 0.0, "theta": 0.0},
        "resolution": 0.05,
    }
    a = client.request("POST", "/v1/subgoal", json.dumps(body).encode())
    assert a["reason"] == "q-map" and a["pixel"] != [16, 16] and math.isfinite(a["q"])
    assert math.isclose(math.hypot(a["x"], a["y"]), 0.25)
    with pytest.raises(ServiceError, match="422: local_map.shape"):
        client.subgoal(np.full((64, 64), k, np.uint8), "bed", (0, 0, 0), 0.05)
    with pytest.raises(ServiceError, match="422: target: 'wall'"):
        client.subgoal(local, "wall", (0, 0, 0), 0.05)


def test_the_gsp_free_network_builds_no_graph_from_a_posted_global_map(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import kgnav.systems.hspnav.perception as perception
    from kgnav.systems.hspnav.agent import HSPNavSubgoalPolicy
    from kgnav.systems.hspnav.learner import HSPNavRun, train_hspnav
    from kgnav.systems.hspnav.model import HSPNavConfig

    run = HSPNavRun(
        model=HSPNavConfig(map_size=32, dim=16, gsp=False),
        envs=1,
        episodes=2,
        warmup=2,
        batch=2,
        replay=10,
        max_steps=4,
        category_houses=2,
        gt_semantics=True,
    )
    train_hspnav(run, tmp_path, iterations=3, quiet=True)
    policy = HSPNavSubgoalPolicy(str(tmp_path))
    names = list(policy.categories.names)
    k = len(names)
    local = np.full((32, 32), k, np.uint8)
    local[10:22, 10:22] = 0
    world = np.full((80, 80), k, np.uint8)
    world[20:40, 20:40] = names.index("bed")
    built = []
    real = perception.gsp_arrays
    monkeypatch.setattr(perception, "gsp_arrays", lambda top, *a, **kw: built.append(top.size) or real(top, *a, **kw))
    with_map = policy.choose(local, names.index("bed"), k, 0.05, global_map=world)
    without = policy.choose(local, names.index("bed"), k, 0.05)
    assert (with_map.row, with_map.col, with_map.q) == (without.row, without.col, without.q)
    assert built == [1, 1]  # only the empty graph, never the posted map's


def test_several_worker_processes_serve_the_trained_model(trained_run: Path) -> None:
    """``kgnav serve --workers 2``: two processes, each with the run's network, behind one port."""
    import subprocess
    import sys
    import time

    from kgnav.serve.local import free_port

    port = free_port()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "kgnav.cli",
            "serve",
            "--port",
            str(port),
            "--workers",
            "2",
            "--checkpoint",
            str(trained_run),
            "--log-level",
            "error",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        client = Client(f"http://127.0.0.1:{port}")
        deadline = time.monotonic() + 120
        pids: set[int] = set()
        while len(pids) < 2 and time.monotonic() < deadline:  # a fresh connection may reach either worker
            try:
                pids.add(int(Client(f"http://127.0.0.1:{port}").health()["pid"]))
            except OSError:
                time.sleep(0.1)
        assert len(pids) == 2 and server.pid not in pids
        v = client.version()
        assert v["model"] == "hspnav" and v["map_size"] == 32
        k = len(v["categories"])
        local = np.full((32, 32), k, np.uint8)
        local[10:22, 10:22] = 0
        assert client.subgoal(local, "bed", (0.0, 0.0, 0.0), 0.05)["reason"] == "q-map"
    finally:
        server.terminate()
        out = server.communicate(timeout=30)[0].decode()
    assert "Traceback" not in out, out


def test_workers_must_be_positive() -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "kgnav.cli", "serve", "--workers", "0"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 2 and "argument --workers: 0 is out of range: give >= 1" in proc.stderr


def _valid_body() -> dict[str, object]:
    return {"local_map": encode_map(_room()), "target": "bed", "pose": {"x": 0, "y": 0, "theta": 0}, "resolution": 0.05}


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ('{"resolution": 1' + "0" * 400 + "}", "resolution"),  # a 400-digit integer
        ("[" * 100_000 + "]" * 100_000, "body: JSON nested too deep"),
    ],
    ids=["400-digit-number", "100k-deep"],
)
def test_numbers_and_nesting_out_of_range_are_refused_not_500(client: Client, body: str, field: str) -> None:
    raw = (
        body
        if not body.startswith('{"resolution"')
        else json.dumps(_valid_body())[:-1] + ', "resolution": 1' + "0" * 400 + "}"
    )
    with pytest.raises(ServiceError) as err:
        client.request("POST", "/v1/subgoal", raw.encode())
    assert err.value.status == 422 and err.value.detail.startswith(field) and len(err.value.detail) < 300


@pytest.mark.parametrize(
    ("edges", "why"),
    [
        ([[0, 1e30]], "expected [[i, j], ...] integer"),
        ([[0, 1.5]], "expected [[i, j], ...] integer"),
        ([[0.0, 1.0]], "expected [[i, j], ...] integer"),
        ([[0, True]], "expected [[i, j], ...] integer"),
        ([0, 1], "expected [[i, j], ...] integer"),
        ([[0, 10**30]], "an index outside [0, 2)"),
    ],
)
def test_edge_indices_that_are_not_integers_are_refused_not_truncated(client: Client, edges: object, why: str) -> None:
    body = {"positions": [[0, 0], [1, 0]], "edges": edges, "current": 0, "goal": 1}
    with pytest.raises(ServiceError) as err:
        client.request("POST", "/v1/next_viewpoint", json.dumps(body).encode())
    assert err.value.status == 422 and err.value.detail.startswith(f"edges: {why}")


@pytest.mark.parametrize("content_type", ["text/plain", None, "application/x-www-form-urlencoded"])
def test_a_body_that_is_not_json_by_its_content_type_gets_415(client: Client, content_type: str | None) -> None:
    for path in ("/v1/subgoal", "/v1/next_viewpoint"):
        with pytest.raises(ServiceError) as err:
            client.request("POST", path, json.dumps(_valid_body()).encode(), content_type=content_type)
        assert err.value.status == 415 and "application/json" in err.value.detail
    answer = client.request(
        "POST", "/v1/subgoal", json.dumps(_valid_body()).encode(), "application/json; charset=utf-8"
    )
    assert answer["reason"] == "frontier"


def test_openapi_describes_every_request_and_answer(client: Client) -> None:
    spec = client.request("GET", "/openapi.json")
    schemas = spec["components"]["schemas"]
    for path, request, answer in [
        ("/v1/subgoal", "SubgoalRequest", "SubgoalAnswer"),
        ("/v1/next_viewpoint", "NextViewpointRequest", "NextViewpointAnswer"),
    ]:
        post = spec["paths"][path]["post"]
        assert post["requestBody"]["content"]["application/json"]["schema"]["$ref"].endswith(request)
        assert post["responses"]["200"]["content"]["application/json"]["schema"]["$ref"].endswith(answer)
        assert {"413", "415", "422"} <= set(post["responses"])
    assert {"local_map", "target", "pose", "resolution"} <= set(schemas["SubgoalRequest"]["required"])
    assert set(schemas["WireMap"]["properties"]) == {"data", "shape", "dtype", "encoding"}
    assert schemas["NextViewpointRequest"]["properties"]["edges"]["items"]["items"]["type"] == "integer"


def test_a_large_global_map_does_not_hold_up_other_requests(trained) -> None:  # type: ignore[no-untyped-def]
    """A 1024² global map's object graph is built off the event loop: health answers meanwhile."""
    import time

    client, names = trained
    k = len(names)
    rng = np.random.default_rng(0)
    world = np.full((1024, 1024), k, np.int32)
    for r, c in rng.integers(0, 1000, (400, 2)):
        world[r : r + 20, c : c + 20] = rng.integers(2, k)
    local = np.full((32, 32), k, np.uint8)
    local[10:22, 10:22] = 0
    body = {
        "local_map": encode_map(local),
        "global_map": encode_map(world),
        "global_origin": {"x": -4.0, "y": -3.0},
        "target": "bed",
        "pose": {"x": 1.0, "y": 2.0, "theta": 0.3},
        "resolution": 0.05,
    }
    raw = json.dumps(body).encode()
    spent: list[float] = []

    def large() -> None:
        c = Client(f"http://{client.host}:{client.port}")
        start = time.perf_counter()
        for _ in range(4):
            assert c.request("POST", "/v1/subgoal", raw)["reason"] == "q-map"
        spent.append(time.perf_counter() - start)

    worker = threading.Thread(target=large)
    waits = []
    worker.start()
    while worker.is_alive():
        start = time.perf_counter()
        assert client.health()["status"] == "ok"
        waits.append(time.perf_counter() - start)
    worker.join()
    assert spent and len(waits) >= 4
    assert max(waits) < spent[0] / 4  # never behind a whole large request


def test_concurrent_requests_share_one_forward_pass_and_get_their_own_answers(trained) -> None:  # type: ignore[no-untyped-def]
    client, names = trained
    k = len(names)
    rng = np.random.default_rng(1)
    bodies = []
    for i in range(24):
        local = np.full((32, 32), k, np.uint8)
        local[8:24, 8:24] = 0
        local[rng.integers(8, 24), rng.integers(8, 24)] = names.index("bed")
        bodies.append({"local_map": encode_map(local), "target": ["bed", "table", "sofa"][i % 3]})
        bodies[-1] |= {"pose": {"x": float(i), "y": 0.0, "theta": 0.1 * i}, "resolution": 0.05}
    alone = [client.request("POST", "/v1/subgoal", json.dumps(b).encode()) for b in bodies]
    before = client.version()["batching"]
    together: list[dict[str, object]] = [{}] * len(bodies)

    def post(i: int) -> None:
        c = Client(f"http://{client.host}:{client.port}")
        together[i] = c.request("POST", "/v1/subgoal", json.dumps(bodies[i]).encode())

    threads = [threading.Thread(target=post, args=(i,)) for i in range(len(bodies))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    after = client.version()["batching"]
    for a, b in zip(alone, together, strict=True):
        assert a["pixel"] == b["pixel"] and math.isclose(a["q"], b["q"], rel_tol=1e-4, abs_tol=1e-5)  # type: ignore[arg-type]
        assert (a["x"], a["y"]) == (b["x"], b["y"])
    assert after["requests"] - before["requests"] == len(bodies)
    assert after["batches"] - before["batches"] < len(bodies) and after["largest"] > 1  # some were batched
