"""``kgnav serve``: HSPNav's sub-goal service over HTTP (:mod:`kgnav.serve.app`; the ``serve`` extra)."""

from __future__ import annotations

import argparse
from typing import Any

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
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--body-limit", type=int, default=8 * 1024 * 1024, help="largest request body in bytes (8 MiB)")
    p.add_argument("--log-level", default="warning", help="uvicorn's log level (default warning)")
    p.add_argument("--checkpoint", help="a `kgnav train hspnav` run to serve (default: the target-or-frontier policy)")
    p.add_argument("--device", default="cpu", help="the model's device (default cpu)")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="server processes, each with its own copy of the model and one torch thread "
        "(default 1: one process, torch's default threads); e.g. one per core",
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
    if args.body_limit < 1024:
        raise ConfigError("--body-limit", args.body_limit, fix="at least 1024 bytes")
    if args.workers < 1:
        raise ConfigError("--workers", args.workers, fix="at least 1 server process")
    os.environ.update(
        {
            service.ENV_BODY_LIMIT: str(args.body_limit),
            service.ENV_DEVICE: args.device,
            service.ENV_CHECKPOINT: args.checkpoint or "",
        }
    )
    if args.workers == 1:
        uvicorn.run(service.app_from_env(), host=args.host, port=args.port, log_level=args.log_level)
        return 0
    if args.checkpoint:  # a bad run fails here, once, rather than in every worker
        from kgnav.planners.hspnav import load_hspnav

        load_hspnav(args.checkpoint, "cpu")
    os.environ["OMP_NUM_THREADS"] = "1"  # the workers share the cores: one torch thread each
    uvicorn.run(
        "kgnav.serve.app:app_from_env",
        factory=True,
        workers=args.workers,
        host=args.host,
        port=args.port,
        log_level=args.log_level,
    )
    return 0
