"""A Python client of the sub-goal service (standard library only): what a robot's ROS node would wrap.

Examples:
    A client against a running ``kgnav serve`` (not run here)::

        client = Client("http://127.0.0.1:8000")
        answer = client.subgoal(local_labels, target="table", pose=(1.0, 2.0, 0.3), resolution=0.05)
        answer["x"], answer["y"]  # where the robot's navigation stack goes next
"""

from __future__ import annotations

import http.client
import json
import threading
from collections.abc import Sequence
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ServiceError

from .maps import encode_map

__all__ = ["Client"]


class Client:
    """Calls the service over one keep-alive connection per thread.

    Args:
        url: The service's base address.
        timeout: Seconds per request.

    Raises:
        ServiceError: The service refused a request (its status and the message naming the field).
    """

    def __init__(self, url: str = "http://127.0.0.1:8000", timeout: float = 10.0) -> None:
        parts = urlsplit(url)
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self.timeout = timeout
        self._local = threading.local()

    def _connection(self) -> http.client.HTTPConnection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = self._local.conn = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
        return conn  # type: ignore[no-any-return]

    def request(
        self, method: str, path: str, body: bytes | None = None, content_type: str | None = "application/json"
    ) -> dict[str, Any]:
        """One call; the JSON answer, or :class:`ServiceError` for a 4xx / 5xx status."""
        headers = {"Content-Type": content_type} if body is not None and content_type else {}
        for attempt in range(2):  # a keep-alive connection the server closed: reconnect once
            conn = self._connection()
            try:
                conn.request(method, path, body=body, headers=headers)
                response = conn.getresponse()
                data = response.read()
                break
            except (http.client.HTTPException, ConnectionError):
                conn.close()
                self._local.conn = None
                if attempt:
                    raise
        answer = json.loads(data) if data else {}
        if response.status >= 400:
            raise ServiceError(response.status, str(answer.get("detail", answer)))
        return answer  # type: ignore[no-any-return]

    def health(self) -> dict[str, Any]:
        """``GET /v1/health``."""
        return self.request("GET", "/v1/health")

    def version(self) -> dict[str, Any]:
        """``GET /v1/version``: the version, the model, the categories the maps' ids mean."""
        return self.request("GET", "/v1/version")

    def subgoal(
        self,
        local_map: NDArray[Any],
        target: str,
        pose: Sequence[float],
        resolution: float,
        *,
        global_map: NDArray[Any] | None = None,
        step: float | None = None,
    ) -> dict[str, Any]:
        """``POST /v1/subgoal`` with a label map ``(M, M)`` or a channel map ``(K + 1, M, M)``."""
        body: dict[str, Any] = {
            "local_map": encode_map(local_map),
            "target": target,
            "pose": {"x": float(pose[0]), "y": float(pose[1]), "theta": float(pose[2])},
            "resolution": float(resolution),
        }
        if global_map is not None:
            body["global_map"] = encode_map(global_map)
        if step is not None:
            body["step"] = float(step)
        return self.request("POST", "/v1/subgoal", json.dumps(body).encode())

    def next_viewpoint(
        self,
        positions: NDArray[np.floating] | Sequence[Sequence[float]],
        edges: NDArray[np.integer] | Sequence[Sequence[int]],
        current: int,
        goal: int | None = None,
        visited: Sequence[int] = (),
    ) -> dict[str, Any]:
        """``POST /v1/next_viewpoint``: the next node towards ``goal`` (or the nearest unvisited one)."""
        body = {
            "positions": np.asarray(positions, float).tolist(),
            "edges": np.asarray(edges, int).tolist(),
            "current": int(current),
            "goal": None if goal is None else int(goal),
            "visited": [int(v) for v in visited],
        }
        return self.request("POST", "/v1/next_viewpoint", json.dumps(body).encode())
