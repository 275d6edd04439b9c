"""The ``kgnav`` command line: thin subcommands over the library.

Subcommands import their heavy dependencies only when they run, so ``kgnav --help`` and ``kgnav eval``
never import torch. Every :class:`kgnav.errors.KgnavError` becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from kgnav.errors import KgnavError

__all__ = ["main"]

Handler = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with one sub-parser per subcommand."""
    from kgnav.cli import eval_cmd, kg_cmd, run_cmd, serve_cmd, train_cmd

    parser = argparse.ArgumentParser(
        prog="kgnav", description="Commonsense knowledge and embodied navigation on one graph substrate."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in (eval_cmd, kg_cmd, run_cmd, serve_cmd, train_cmd):
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except KgnavError as err:
        command = " ".join(
            filter(None, [args.command, getattr(args, "kg_command", None), getattr(args, "model", None)])
        )
        print(f"kgnav {command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
