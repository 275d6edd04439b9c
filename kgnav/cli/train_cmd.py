"""``kgnav train <system>``: train (or resume) a learned system, with a command line generated from its config.

The systems are the registry's kind ``system`` (a plug-in's included); each one's options are its
``config.Config`` dataclass, parsed by ``tyro`` (:func:`kgnav.systems.common.parse_config`): the common
ones (``--out --iterations --seed --device --threads --minutes --quiet --extend``) the same in every
system, then the system's own fields, its model's under ``--model.*``, each with its docstring as help.
"""

from __future__ import annotations

import argparse
import inspect
import json
from typing import Any

__all__ = ["add_parser"]

SHOWN = ("iterations", "budget", "complete", "elapsed_s", "env_steps", "episodes", "cut")


def add_parser(sub: Any) -> None:
    """Register ``train`` with one sub-command per registered system."""
    from kgnav.registry import get, names

    p = sub.add_parser(
        "train",
        help=f"train a learned system ({', '.join(names('system'))})",
        description="Train (or resume) a learned system into a run folder; `kgnav train SYSTEM --help` lists "
        "its options (generated from its typed config).",
    )
    systems = p.add_subparsers(dest="model", metavar="SYSTEM", required=True)
    for name in names("system"):
        system = get("system", name)
        if system.package is None:
            continue
        s = systems.add_parser(name, help=system.paper, add_help=False)
        s.set_defaults(handler=run_train, passthrough=True, system=name)


def run_train(args: argparse.Namespace) -> int:
    """Parse the system's options, train, print the summary (and the evaluation asked for)."""
    from kgnav.registry import get
    from kgnav.systems.common import parse_config

    system = get("system", args.system)
    config_class = system.config()
    description = inspect.cleandoc(config_class.__doc__ or "")
    config = parse_config(config_class, args.extra, f"kgnav train {args.system}", description=description)
    run = system.train(config, config.out)
    summary = run.summary
    stages = {k: v for k, v in summary.items() if isinstance(v, dict) and "iterations" in v}
    shown = {k: v for k, v in summary.items() if k in SHOWN}
    shown.update({k: {c: v[c] for c in SHOWN if c in v} for k, v in stages.items()})
    print(json.dumps(shown, default=str))
    printed = {k: v for k, v in run.evaluation.items() if not (isinstance(v, dict) and "rows" in v)}
    if printed:  # SMCN prints its own table
        print(json.dumps(printed, indent=1, default=str))
    return 0
