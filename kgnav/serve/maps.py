"""The wire form of a map (base64 bytes, shape, dtype) and its checks; no web framework needed here.

A map travels as ``{"data": base64, "shape": [...], "dtype": "...", "encoding": "labels" | "channels"}``:
``labels`` is an ``(M, M)`` integer map of category ids (K = unknown), ``channels`` a ``(K + 1, M, M)``
float map of confidences whose last channel is "unknown" (HSPNav's local map). :func:`decode_map` turns
one into the ``(M, M)`` category ids a :class:`~kgnav.planners.subgoal.SubgoalPolicy` reads, or raises
:class:`MapError` naming the field, the bad value and the fix — what the service answers with 422.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.planners.subgoal import labels_of_channels

__all__ = ["CHANNEL_DTYPES", "LABEL_DTYPES", "MAX_SIDE", "MapError", "decode_map", "encode_map"]

LABEL_DTYPES = ("uint8", "int16", "int32")
CHANNEL_DTYPES = ("float16", "float32")
MAX_SIDE = 1024
"""The largest map side the service accepts (cells)."""


class MapError(ValueError):
    """A malformed map: ``field`` names where (``local_map.shape``), ``str()`` says what and the fix."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


def encode_map(array: NDArray[Any], encoding: str | None = None) -> dict[str, Any]:
    """The wire form of a label map ``(M, M)`` or a channel map ``(K + 1, M, M)``."""
    a = np.ascontiguousarray(array)
    kind = encoding or ("labels" if a.ndim == 2 else "channels")
    return {
        "data": base64.b64encode(a.tobytes()).decode("ascii"),
        "shape": list(a.shape),
        "dtype": str(a.dtype),
        "encoding": kind,
    }


def decode_map(wire: object, field: str, classes: int, *, square: bool = True) -> NDArray[np.int64]:
    """Check and decode a wire map into ``(M, M)`` category ids (``classes`` = K is "unknown")."""
    if not isinstance(wire, Mapping):
        raise MapError(field, "expected an object {data, shape, dtype, encoding}")
    encoding = wire.get("encoding", "labels")
    if encoding not in ("labels", "channels"):
        raise MapError(f"{field}.encoding", f"{encoding!r}; use 'labels' or 'channels'")
    dtype = wire.get("dtype")
    allowed = LABEL_DTYPES if encoding == "labels" else CHANNEL_DTYPES
    if dtype not in allowed:
        raise MapError(f"{field}.dtype", f"{dtype!r}; a {encoding} map is one of {', '.join(allowed)}")
    shape = wire.get("shape")
    ndim = 2 if encoding == "labels" else 3
    if not isinstance(shape, list) or len(shape) != ndim or not all(isinstance(v, int) for v in shape):
        want = "[M, M]" if ndim == 2 else f"[{classes + 1}, M, M]"
        raise MapError(f"{field}.shape", f"{shape!r}; a {encoding} map has shape {want}")
    if min(shape) < 1 or max(shape) > MAX_SIDE:
        raise MapError(f"{field}.shape", f"{shape}; sides between 1 and {MAX_SIDE}")
    side = shape[-2:]
    if square and (side[0] != side[1] or side[0] < 4 or side[0] % 2):
        raise MapError(f"{field}.shape", f"{shape}; the local map is square with an even side of at least 4")
    if encoding == "channels" and shape[0] != classes + 1:
        raise MapError(f"{field}.shape", f"{shape[0]} channels; the service has K + 1 = {classes + 1}")
    data = wire.get("data")
    if not isinstance(data, str):
        raise MapError(f"{field}.data", "expected a base64 string")
    try:
        raw = base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError):
        raise MapError(f"{field}.data", "not valid base64") from None
    expected = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if len(raw) != expected:
        raise MapError(f"{field}.data", f"{len(raw)} bytes; shape {shape} of {dtype} needs {expected}")
    array = np.frombuffer(raw, dtype=dtype).reshape(shape)
    if encoding == "channels":
        if not np.isfinite(array).all():
            raise MapError(f"{field}.data", "NaN or infinite confidences; each lies in [0, 1]")
        if array.min() < 0 or array.max() > 1:
            raise MapError(f"{field}.data", "confidences outside [0, 1]")
        return labels_of_channels(array.astype(np.float32))
    labels = array.astype(np.int64)
    if labels.min() < 0 or labels.max() > classes:
        bad = int(labels.min()) if labels.min() < 0 else int(labels.max())
        raise MapError(f"{field}.data", f"category id {bad}; ids lie in 0 .. {classes} ({classes} = unknown)")
    return labels
