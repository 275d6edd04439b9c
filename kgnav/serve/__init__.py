"""HSPNav's sub-goal service (``kgnav serve``, the ``serve`` extra) and its client.

:mod:`kgnav.serve.app` needs FastAPI (``pip install 'kgnav[serve]'``); :class:`Client` and the map wire
form (:mod:`kgnav.serve.maps`) need only the standard library and numpy.
"""

from __future__ import annotations

from .client import Client
from .maps import MapError, decode_map, encode_map

__all__ = ["Client", "MapError", "decode_map", "encode_map"]
