"""The service on a free loopback port in a background thread, for tests, examples and notebooks.

Examples:
    A server and its address for the length of a ``with`` block (needs the ``serve`` extra)::

        with serving(create_app()) as url:
            Client(url).health()
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Iterator

__all__ = ["free_port", "serving"]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port of ``host`` that nothing listens on now."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serving(app: object, host: str = "127.0.0.1", start_timeout: float = 10.0) -> Iterator[str]:
    """Run ``app`` with uvicorn in a daemon thread on a free port of ``host``; yields its base URL.

    Raises:
        TimeoutError: The server did not start within ``start_timeout`` seconds.
    """
    import uvicorn

    port = free_port(host)
    server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="error"))  # type: ignore[arg-type]
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + start_timeout
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            server.should_exit = True
            raise TimeoutError(f"the service did not start on {host}:{port} within {start_timeout} s")
        time.sleep(0.02)
    try:
        yield f"http://{host}:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=5)
