"""What every ``kgnav train <system>`` shares: the common options, the result, and the command line.

Each system's ``config.py`` holds one ``Config`` dataclass: :class:`Common` (the same options in every
system) and the system's own fields, its model's config nested in it. The command line is generated from
it by ``tyro``, flat (``--dim``, not ``--model.dim``: the fields of one system's configs are named apart,
and a clash fails its ``--help`` test), the field docstrings becoming the help, so a field added to a
config is an option with no other edit; its ``learner.py`` holds ``train(config, out) -> Run``.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from kgnav.errors import ConfigError

__all__ = ["Common", "Run", "check_count", "check_positive", "check_resume", "command_json", "parse_config", "project"]

C = TypeVar("C")


def project(config: Any, target: type[C]) -> C:
    """The ``target`` dataclass made of ``config``'s fields of the same names (a system config's run part)."""
    from dataclasses import fields

    return target(**{f.name: getattr(config, f.name) for f in fields(target)})  # type: ignore[arg-type]


def check_count(name: str, value: int, minimum: int = 1) -> None:
    """Refuse an integer below ``minimum``.

    Raises:
        ConfigError: Naming ``name`` and the value.
    """
    if value < minimum:
        raise ConfigError(name, value, fix=f"{minimum} or more")


def check_positive(name: str, value: float | None, below: float | None = None) -> None:
    """Refuse a number that is not finite and above 0 (and under ``below``, when given); ``None`` passes.

    Raises:
        ConfigError: Naming ``name`` and the value.
    """
    if value is None:
        return
    if not (math.isfinite(value) and value > 0 and (below is None or value < below)):
        span = f"in (0, {below:g})" if below is not None else "above 0"
        raise ConfigError(name, value, fix=f"a finite number {span}")


@dataclass(frozen=True, kw_only=True)
class Common:
    """The options of every ``kgnav train <system>`` (each field's docstring is its help)."""

    out: Path
    """The run folder (a run of the same system there is resumed; another system's is refused)."""
    iterations: int = 200
    """The update budget (the same for every variant of a comparison)."""
    seed: int = 0
    """Seed of the model, the data order and every sampled action."""
    device: str = "cpu"
    """Where to train: cpu, cuda or cuda:N."""
    threads: int = 1
    """torch threads per process on CPU."""
    minutes: float | None = None
    """A wall-clock cap; a run it cuts says so and is incomplete (None: no cap)."""
    quiet: bool = False
    """No progress bars."""
    extend: bool = False
    """Resume the run with a larger --iterations than its budget (otherwise refused)."""
    snapshot_every: int | None = None
    """Keep the weights every N updates (OUT/snapshots/): the points of a learning curve (None: none)."""

    def loop_options(self) -> dict[str, Any]:
        """The common options as the keyword arguments of the systems' training functions."""
        names = ("iterations", "seed", "device", "threads", "minutes", "quiet", "extend", "snapshot_every")
        return {name: getattr(self, name) for name in names}

    def __post_init__(self) -> None:
        check_count("iterations", self.iterations)
        check_count("threads", self.threads)
        check_positive("minutes", self.minutes)
        if self.snapshot_every is not None:
            check_count("snapshot_every", self.snapshot_every)
        if not re.fullmatch(r"cpu|cuda(:\d+)?|mps", self.device):
            raise ConfigError("device", self.device, fix="cpu, cuda or cuda:N")


@dataclass
class Run:
    """What ``train(config, out)`` returns.

    Attributes:
        folder: The run folder.
        summary: The training summary (updates done, budget, whether complete, time, counts).
        evaluation: What the system scored after training, by split (empty without ``--eval``).
    """

    folder: Path
    summary: dict[str, Any]
    evaluation: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Whether every stage trained its whole budget."""
        parts = [self.summary, *(v for v in self.summary.values() if isinstance(v, dict) and "complete" in v)]
        return all(bool(p.get("complete", True)) for p in parts)


_BOX = str.maketrans("", "", "╭╮╰╯│┃┏┓┗┛")


def _one_line(text: str, prog: str) -> str:
    """Tyro's boxed error as one line: its title, then what the box says before its help text."""
    lines = [line.translate(_BOX).strip() for line in text.splitlines()]
    separator = [bool(line) and set(line) <= set("-─━") for line in lines]
    sections: list[list[str]] = [[]]
    for line, is_separator in zip(lines, separator, strict=True):
        if is_separator:
            sections.append([])
        elif line:
            sections[-1].append(line.strip("─ "))
    title = " ".join(sections[0]).strip()
    body = " ".join(sections[1]) if len(sections) > 1 else ""
    if "bad value for " in body:  # a config's own check (a ConfigError inside tyro): its message says it all
        body, title = body[body.index("bad value for ") :], ""
    if title and body.startswith(title):
        title = ""
    message = f"{title}: {body}" if title and body else (title or body or "bad arguments")
    return f"{prog}: error: {message} (see {prog} --help)"


def parse_config(config: type[C], args: Sequence[str], prog: str, description: str | None = None) -> C:
    """Parse ``args`` into ``config`` with ``tyro``; a usage error is one line on stderr and exit code 2.

    ``--help`` prints tyro's help (the fields' docstrings) and exits 0.

    Raises:
        SystemExit: On ``--help`` (0) or a usage error (2, after one line on stderr).
        ConfigError: If a value passes the parser but not the config's own checks.
    """
    import tyro

    flat = (tyro.conf.OmitArgPrefixes,)  # --dim, not --model.dim: a config's fields are named apart
    if "-h" in args or "--help" in args:
        tyro.cli(config, args=list(args), prog=prog, description=description, config=flat)
        raise SystemExit(0)  # pragma: no cover - tyro exits after the help
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured), contextlib.redirect_stdout(captured):
            return tyro.cli(config, args=list(args), prog=prog, description=description, config=flat)
    except SystemExit as done:
        if done.code not in (0, None):
            sys.stderr.write(_one_line(captured.getvalue(), prog) + "\n")
        raise


FREE = ("out", "quiet", "threads", "device", "minutes", "extend", "snapshot_every", "iterations", "ray")
"""Fields a resume may change: where and how it runs (Ray or not), the cap, the snapshots, and (``--extend``)
the budget."""
EVALUATION = ("eval", "eval_episodes", "eval_appearance", "workers", "test_houses")
"""Fields of the evaluation after training, which a resume may change too."""


def command_json(config: Any) -> dict[str, Any]:
    """A typed configuration as flat JSON values by field name, as the command line names them.

    What ``config.json`` records as ``command``: a nested dataclass's fields (AZHP's ``model``) sit beside
    the others, as ``--dim`` does.
    """
    import dataclasses
    import json

    def flat(obj: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            out.update(flat(value) if dataclasses.is_dataclass(value) else {f.name: value})
        return out

    return json.loads(json.dumps(flat(config), default=str))  # type: ignore[no-any-return]


def check_resume(config: Any, out: str | Path, system: str) -> None:
    """Refuse, before anything is built, a resume of ``out`` with another configuration or budget.

    The run's ``config.json`` records the configuration of the command that started it; a resume must
    repeat every field but :data:`FREE` and :data:`EVALUATION`, and its ``--iterations`` unless
    ``--extend`` grows it. A run without that record (a library call, an older run) is checked by the
    training loop instead, after its setup.

    Raises:
        ConfigError: If ``out`` is a file or holds another system's run; naming the fields that differ, or
            the run's budget.
    """
    from kgnav.runs import run_command, run_system

    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("out", str(folder), fix="a folder for the run (this is a file)")
    other = run_system(folder)
    if other is not None and other != system:
        raise ConfigError("out", str(folder), fix=f"a new folder: this one holds a `kgnav train {other}` run")
    saved = run_command(folder) if folder.is_dir() else None
    if saved is None or not ((folder / "state.pt").is_file() or any(folder.glob("*/state.pt"))):
        return  # a new run, or one that never reached its first checkpoint
    mine = command_json(config)
    differs = sorted(k for k in set(mine) | set(saved) if k not in FREE + EVALUATION and mine.get(k) != saved.get(k))
    if differs:
        shown = ", ".join(f"--{k.replace('_', '-')} ({saved.get(k)} -> {mine.get(k)})" for k in differs[:4])
        raise ConfigError(
            "config",
            f"differs from the run's in {shown}",
            fix=f"use a new --out, or the configuration saved in {folder / 'config.json'}",
        )
    budget, asked = saved.get("iterations"), int(mine["iterations"])
    if not isinstance(budget, int) or asked == budget or (config.extend and asked > budget):
        return
    if config.extend:
        raise ConfigError("iterations", asked, fix=f"--extend grows a budget: give more than {budget} updates")
    raise ConfigError(
        "iterations",
        asked,
        fix=f"the run's budget is --iterations {budget}: resume with it, or --iterations {asked} --extend to grow it",
    )
