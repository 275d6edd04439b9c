"""``kgnav serve``: HSPNav's sub-goal service over HTTP (:mod:`kgnav.serve.app`; the ``serve`` extra)."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``serve``."""
    p = sub.add_parser("serve", help="the sub-goal service (POST /v1/subgoal, /v1/next_viewpoint)",
                       description="Serve sub-goals for local semantic maps and next viewpoints for posted "
                       "graphs over HTTP (FastAPI + uvicorn: pip install 'kgnav[serve]').")  # fmt: skip
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--body-limit", type=int, default=8 * 1024 * 1024, help="largest request body in bytes (8 MiB)")
    p.add_argument("--log-level", default="warning", help="uvicorn's log level (default warning)")
    p.add_argument("--checkpoint", help="a `kgnav train hspnav` run to serve (default: the target-or-frontier policy)")
    p.add_argument("--device", default="cpu", help="the model's device (default cpu)")
    p.set_defaults(handler=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    """Run the service until interrupted."""
    from kgnav.errors import ConfigError

    try:
        import uvicorn

        from kgnav.serve.app import create_app
    except ImportError as err:
        raise ConfigError("serve", f"{err.name} is not installed", fix="pip install 'kgnav[serve]'") from None
    if args.body_limit < 1024:
        raise ConfigError("--body-limit", args.body_limit, fix="at least 1024 bytes")
    if args.checkpoint:
        from kgnav.planners.hspnav import HSPNavSubgoalPolicy

        policy = HSPNavSubgoalPolicy(args.checkpoint, device=args.device)
        app = create_app(policy, categories=policy.categories.names, body_limit=args.body_limit)
    else:
        app = create_app(body_limit=args.body_limit)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level)
    return 0
