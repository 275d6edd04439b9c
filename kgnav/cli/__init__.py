"""The ``kgnav`` command line: thin subcommands over the library.

Subcommands import their heavy dependencies only when they run, so ``kgnav --help`` and ``kgnav eval``
never import torch. Every :class:`kgnav.errors.KgnavError` becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from kgnav.errors import KgnavError

__all__ = ["entry", "finish", "main"]

Handler = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with one sub-parser per subcommand."""
    from kgnav.cli import eval_cmd, kg_cmd, render_cmd, run_cmd, serve_cmd, train_cmd
    from kgnav.cli.args import OneLineParser

    parser = OneLineParser(
        prog="kgnav", description="Commonsense knowledge and embodied navigation on one graph substrate."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in (eval_cmd, kg_cmd, run_cmd, render_cmd, serve_cmd, train_cmd):
        module.add_parser(sub)
    return parser


_console = False  # True in the ``kgnav`` console script (entry()), False for callers of main()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra and not getattr(args, "passthrough", False):
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as done:  # a usage error (one line, :class:`~kgnav.cli.args.OneLineParser`) or --help
        return done.code if isinstance(done.code, int) else 2
    args.extra = extra  # a passthrough command's own parser reads them (`kgnav train <system>`: its config)
    handler: Handler = args.handler
    try:
        return handler(args)
    except SystemExit as done:  # a passthrough parser's usage error (one line) or --help
        return done.code if isinstance(done.code, int) else 2
    except KgnavError as err:
        command = " ".join(
            filter(None, [args.command, getattr(args, "kg_command", None), getattr(args, "model", None)])
        )
        print(f"kgnav {command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        return 0


def entry() -> None:
    """The ``kgnav`` console script (and ``python -m kgnav.cli``): :func:`main`, then exit with its code."""
    global _console
    _console = True
    raise SystemExit(main())


def finish(code: int = 0) -> int:
    """End a command whose work is done and printed.

    In the console script this flushes stdout and stderr and leaves the process at once, before the
    interpreter frees, one by one, the millions of objects the command built (``kgnav eval`` of 70k
    trajectories: 1.47M viewpoint strings, about 0.1 s of its 1.4-1.5 s); called through :func:`main`, it returns
    ``code``. Only for commands with no file or worker left open.
    """
    if _console:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BrokenPipeError:  # e.g. piped into `head`
            pass
        os._exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    entry()
