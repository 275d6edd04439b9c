"""Argument types that check a value where it is typed, and a parser whose errors are one line.

A bad number (``--threads 0``, ``--lr nan``, ``--port 99999``, ``--top -1``) is refused by the parser,
before any heavy import or setup, with the flag, the value and what it takes; nothing downstream has to
guess which field a wrong value came from.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import NoReturn

__all__ = ["OneLineParser", "count", "fraction", "number", "port", "positive"]


class OneLineParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose usage errors are one line on stderr and exit code 2.

    argparse prints the whole usage block before the message; kgnav prints ``PROG: error: MESSAGE (see
    PROG --help)``, the same shape as every other bad input (:func:`kgnav.cli.main`). Sub-parsers inherit
    the class.
    """

    def error(self, message: str) -> NoReturn:
        """Print one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        """Exit with ``status``, printing ``message`` to stderr."""
        if message:
            sys.stderr.write(message)
        raise SystemExit(status)


def count(minimum: int = 1, maximum: int | None = None, what: str = "") -> Callable[[str], int]:
    """An argparse type: an integer in ``[minimum, maximum]`` (``maximum`` ``None``: no upper bound)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum or (maximum is not None and value > maximum):
            span = f"{minimum}..{maximum:,}" if maximum is not None else f">= {minimum}"
            raise argparse.ArgumentTypeError(f"{value} is out of range: give {span}{f' {what}' if what else ''}")
        return value

    parse.__name__ = "count"  # argparse names the type in "invalid <type> value" messages
    return parse


def number(minimum: float | None = None, maximum: float | None = None, strict: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite float in ``[minimum, maximum]`` (``strict``: both bounds excluded)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number")
        low = minimum is not None and (value <= minimum if strict else value < minimum)
        high = maximum is not None and (value >= maximum if strict else value > maximum)
        if low or high:
            lo = "" if minimum is None else f"{'>' if strict else '>='} {minimum:g}"
            hi = "" if maximum is None else f"{'<' if strict else '<='} {maximum:g}"
            raise argparse.ArgumentTypeError(f"{value:g} is out of range: give {' and '.join(filter(None, [lo, hi]))}")
        return value

    parse.__name__ = "number"
    return parse


positive = number(0.0, strict=True)
"""A finite float above 0 (a learning rate, a time cap in minutes, a distance)."""

fraction = number(0.0, 1.0)
"""A finite float in [0, 1] (a rate, a ratio, a probability)."""

port = count(1, 65535, what="(a TCP port)")
"""A TCP port to listen on."""
