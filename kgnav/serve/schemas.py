"""The service's request and answer bodies as JSON Schema (``GET /openapi.json``; ``/docs`` renders them).

The service checks bodies itself (:mod:`kgnav.serve.app`: 422 naming the field, in the words of the
fix); these models only describe them, so a client generator or a reader of ``/docs`` sees every field.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from .maps import CHANNEL_DTYPES, LABEL_DTYPES, MAX_SIDE

__all__ = ["ANSWERS", "REQUESTS", "add_schemas"]


class WireMap(BaseModel):
    """A map: base64 bytes of an ``(M, M)`` label map or a ``(K + 1, M, M)`` confidence map."""

    data: str = Field(description="base64 of the array's bytes, C order")
    shape: list[int] = Field(description=f"[M, M] (labels) or [K + 1, M, M] (channels); sides 1..{MAX_SIDE}")
    dtype: Literal[LABEL_DTYPES + CHANNEL_DTYPES] = Field(  # type: ignore[valid-type]
        description=f"labels: one of {', '.join(LABEL_DTYPES)}; channels: one of {', '.join(CHANNEL_DTYPES)}"
    )
    encoding: Literal["labels", "channels"] = "labels"


class Pose(BaseModel):
    """The robot's pose in the world: position (m) and heading (rad)."""

    x: float
    y: float
    theta: float


class Point(BaseModel):
    """A world point (m)."""

    x: float
    y: float


class SubgoalRequest(BaseModel):
    """``POST /v1/subgoal``: the local map, optionally the global map, the target and the robot's pose."""

    local_map: WireMap = Field(description="the egocentric M × M local map (row 0 ahead, the robot at the centre)")
    global_map: WireMap | None = Field(None, description="the explored map in world axes (the object graph's)")
    global_origin: Point | None = Field(None, description="world (x, y) of the global map's cell (0, 0) corner")
    target: str = Field(description="a category of GET /v1/version's list")
    pose: Pose
    resolution: float = Field(gt=0, description="metres per cell")
    step: float | None = Field(None, gt=0, description="metres to the answered point (default 0.25)")


class SubgoalAnswer(BaseModel):
    """The chosen pixel, its world point and heading, its score and why."""

    pixel: list[int] = Field(description="[row, col] of the local map")
    x: float
    y: float
    beta: float = Field(description="heading towards the point (rad)")
    q: float
    reason: str
    model: str
    version: str


class NextViewpointRequest(BaseModel):
    """``POST /v1/next_viewpoint``: a navigation graph, where the robot is, and a goal (or none: explore)."""

    positions: list[list[float]] = Field(description="[[x, y] or [x, y, z], ...] per node")
    edges: list[list[int]] = Field(default_factory=list, description="[[i, j], ...] integer node indices")
    current: int
    goal: int | None = None
    visited: list[int] = Field(default_factory=list)


class NextViewpointAnswer(BaseModel):
    """The next node, the whole path, its length and why."""

    next: int
    path: list[int]
    distance: float
    reason: str


REQUESTS: dict[str, type[BaseModel]] = {"/v1/subgoal": SubgoalRequest, "/v1/next_viewpoint": NextViewpointRequest}
ANSWERS: dict[str, type[BaseModel]] = {"/v1/subgoal": SubgoalAnswer, "/v1/next_viewpoint": NextViewpointAnswer}


def add_schemas(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` (FastAPI's OpenAPI document) with every request and answer body described."""
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for path, request in REQUESTS.items():
        answer = ANSWERS[path]
        for model in (request, answer):
            body = model.model_json_schema(ref_template="#/components/schemas/{model}")
            components.update(body.pop("$defs", {}))
            components[model.__name__] = body
        operation = schema["paths"][path]["post"]
        content = {"application/json": {"schema": {"$ref": f"#/components/schemas/{request.__name__}"}}}
        operation["requestBody"] = {"required": True, "content": content}
        ok = {"application/json": {"schema": {"$ref": f"#/components/schemas/{answer.__name__}"}}}
        operation.setdefault("responses", {})["200"] = {"description": answer.__doc__, "content": ok}
        for status, why in (("413", "body too large"), ("415", "not application/json"), ("422", "malformed")):
            operation["responses"][status] = {"description": why}
    return schema
