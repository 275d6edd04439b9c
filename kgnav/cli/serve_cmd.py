"""``kgnav serve``: HSPNav's sub-goal service over HTTP (:mod:`kgnav.serve.app`; the ``serve`` extra)."""

from __future__ import annotations

import argparse
import socket
import sys
from typing import Any

from kgnav.cli.args import count, number, port

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``serve``."""
    p = sub.add_parser(
        "serve",
        help="the sub-goal service (POST /v1/subgoal, /v1/next_viewpoint)",
        description="Serve sub-goals for local semantic maps and next viewpoints for posted "
        "graphs over HTTP (FastAPI + uvicorn: pip install 'kgnav[serve]').",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=port, default=8000, help="port (default 8000)")
    p.add_argument(
        "--body-limit", type=count(1024), default=8 * 1024 * 1024, help="largest request body in bytes (8 MiB)"
    )
    p.add_argument("--log-level", default="warning", help="uvicorn's log level (default warning)")
    p.add_argument("--checkpoint", help="a `kgnav train hspnav` run to serve (default: the target-or-frontier policy)")
    p.add_argument("--device", default="cpu", help="the model's device (default cpu)")
    p.add_argument(
        "--allow-partial", action="store_true", help="serve a run that has not finished its budget (default: refused)"
    )
    p.add_argument("--threads", type=count(1), default=1, help="torch threads per server process (default 1)")
    p.add_argument(
        "--workers",
        type=count(1),
        default=1,
        help="server processes, each with its own copy of the model and --threads torch threads "
        "(default 1); e.g. one per core",
    )
    p.add_argument(
        "--max-batch",
        type=count(1, 1024),
        default=16,
        help="most concurrent requests a trained network answers in one forward pass (default 16; 1: no batching)",
    )
    p.add_argument(
        "--batch-wait-ms",
        type=number(0.0, 1000.0),
        default=2.0,
        help="milliseconds a request waits for others to batch with (default 2)",
    )
    p.set_defaults(handler=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    """Run the service until interrupted."""
    import os

    from kgnav.errors import ConfigError

    try:
        import uvicorn

        from kgnav.serve import app as service
    except ImportError as err:
        raise ConfigError("serve", f"{err.name} is not installed", fix="pip install 'kgnav[serve]'") from None
    _check_port(args.host, args.port)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)  # each server process starts torch with this many
    os.environ.update(
        {
            service.ENV_BODY_LIMIT: str(args.body_limit),
            service.ENV_DEVICE: args.device,
            service.ENV_CHECKPOINT: args.checkpoint or "",
            service.ENV_ALLOW_PARTIAL: "1" if args.allow_partial else "",
            service.ENV_MAX_BATCH: str(args.max_batch),
            service.ENV_BATCH_WAIT: str(args.batch_wait_ms / 1000),
        }
    )
    url = f"kgnav serve: http://{args.host}:{args.port} (POST /v1/subgoal, /v1/next_viewpoint; Ctrl-C stops)"
    if args.workers == 1:
        app = service.app_from_env()
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(args.threads)
        print(url, flush=True)
        uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level)
        return 0
    if args.checkpoint:  # a bad run fails here, once, rather than in every worker
        from kgnav.systems.hspnav.agent import load_hspnav

        load_hspnav(args.checkpoint, "cpu", args.allow_partial)
    print(url, flush=True)
    uvicorn.run(
        "kgnav.serve.app:app_from_env",
        factory=True,
        workers=args.workers,
        host=args.host,
        port=args.port,
        log_level=args.log_level,
    )
    return 0


def _check_port(host: str, port: int) -> None:
    """Refuse a port another program holds, before the service builds anything.

    Raises:
        ConfigError: If ``host:port`` cannot be bound (in use, or an address this machine does not have).
    """
    from kgnav.errors import ConfigError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror:
        raise ConfigError("--host", host, fix="an address of this machine, e.g. 127.0.0.1 or 0.0.0.0") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(
            socket.SOL_SOCKET, socket.SO_REUSEADDR, 1
        )  # as uvicorn binds: a closed port's TIME_WAIT is free
        try:
            probe.bind(address)
        except OSError as err:
            raise ConfigError(
                "--port", port, fix=f"a free port ({err.strerror.lower() if err.strerror else err})"
            ) from None
