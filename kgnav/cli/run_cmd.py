"""``kgnav run``, ``kgnav render`` and ``kgnav demo``: planners on environments, pictures, and the demo."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from kgnav.cli.args import count, fraction
from kgnav.cli.limits import MAX_EPISODES

__all__ = ["add_parser", "format_rows"]

SCAN_ENVS = ("r2r", "reverie")
BUILT_IN_KINDS = ("r2r", "reverie", "house", "asknav", "grid", "objectnav")
"""The built-in environments, each named as the task kind it serves (a plug-in's may differ)."""
HOUSE_ENVS = ("house", "asknav")
SHOWN = ("sr", "sr_far", "spl", "osr", "rgs", "rgspl", "rsr", "ne", "tl", "steps", "path_ratio")


def _env_options(p: argparse.ArgumentParser) -> None:
    from kgnav.registry import names

    p.add_argument("--env", required=True, choices=names("env"), help="environment name")
    wrappers = names("wrapper")
    p.add_argument(
        "--wrapper",
        action="append",
        default=[],
        choices=wrappers,
        metavar="NAME",
        help=f"wrap the environment (repeatable, innermost first): {', '.join(wrappers)}",
    )
    p.add_argument("--connectivity", help="folder of <scan>_connectivity.json (r2r, reverie; default: $KGNAV_DATA)")
    p.add_argument("--annotations", help="R2R / REVERIE annotation file (default: the --split file under $KGNAV_DATA)")
    p.add_argument("--objects", help="REVERIE objects-by-viewpoint file")
    p.add_argument(
        "--split",
        default="val_seen",
        help="split: of the scans when --annotations is omitted; of asknav's houses (train, val_seen, "
        "val_unseen) (default val_seen)",
    )
    p.add_argument(
        "--actions",
        choices=("global", "local", "subgoal"),
        default="global",
        help="action layout: of graph envs any explored node (global) or a neighbour / stay / stop "
        "(local, the ASKNAV agent's); of objectnav a cell of the local map (subgoal, HSPNav's) "
        "(default global; objectnav's is stop / forward / turns)",
    )
    p.add_argument(
        "--local-map",
        type=count(8),
        help="objectnav's subgoal layout: the local map's side M (default 128; "
        "a `kgnav train hspnav` model's own M, 64 by default)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of episodes, planners and houses (default 0)")
    from kgnav.graph.grid_layouts import LAYOUTS, REGIONS

    p.add_argument("--world", choices=[*LAYOUTS, *REGIONS], help="grid world or region (env grid; default env1)")
    p.add_argument("--appearance-seed", type=int, help="appearance seed of the grid renders (env grid)")
    p.add_argument("--max-steps", type=count(1), help="step limit (default: 15 on real scans, 40 on houses, 25 ASKNAV)")
    p.add_argument(
        "--max-hops",
        type=count(1),
        help="graph envs: a walking budget beside the step limit, the episode ends after this many edges walked "
        "(--actions global --max-hops 25 walks what the local layout walks in its 25 steps; default none)",
    )
    p.add_argument("--miss-rate", type=fraction, default=0.0, help="detector noise: probability an object is missed")
    p.add_argument("--confusion-rate", type=fraction, default=0.0, help="detector noise: probability a label is wrong")
    p.add_argument(
        "--segmentation",
        choices=("gt", "noisy"),
        help="objectnav's labels: the true ones (gt, the default; HSPNav's +GT) or the tables' seeded "
        "segmentation errors (noisy: 10 %% class confusions, 5 %% flips, 5 %% misses); --miss-rate and "
        "--confusion-rate set those rates",
    )


def _model_options(p: argparse.ArgumentParser, checkpoint_help: str) -> None:
    """``--checkpoint``, ``--device`` and ``--threads``: where a learned planner's model comes from and runs."""
    p.add_argument("--checkpoint", metavar="RUN", help=checkpoint_help)
    p.add_argument(
        "--allow-partial", action="store_true", help="load a run that has not finished its budget (default: refused)"
    )
    p.add_argument("--device", default="cpu", help="a learned planner's device: cpu or cuda (default cpu)")
    p.add_argument(
        "--threads", type=count(1), default=1, help="torch threads per process (default 1; the workers share the cores)"
    )


def add_parser(sub: Any) -> None:
    """Register ``run`` (``render`` and ``demo``: :mod:`kgnav.cli.render_cmd`)."""
    from kgnav.registry import names

    p = sub.add_parser(
        "run",
        help="run a planner on an environment; write predictions for kgnav eval",
        description="Roll a planner out on N episodes; write predictions kgnav eval reads.",
    )
    _env_options(p)
    p.add_argument(
        "--planner",
        choices=_planners(names),
        help="planner name (with --checkpoint RUN it may be omitted: the run's config.json names its system)",
    )
    p.add_argument(
        "--episodes", type=count(1, MAX_EPISODES), help="number of episodes (default: every instruction; 100 on houses)"
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument("--workers", type=count(1), default=1, help="processes (default 1)")
    group.add_argument(
        "--ray",
        nargs="?",
        const=True,
        default=False,
        metavar="ADDRESS",
        help="run on Ray: a local cluster, or the cluster at ADDRESS",
    )
    _model_options(p, "a run folder of `kgnav train <system>` (akcr, azhp, hspnav, sfodnav)")
    p.add_argument(
        "--lockstep",
        type=count(1),
        default=1,
        metavar="B",
        help="episodes a process steps at once, one batched decision a step (slot agents: akcr, azhp, hspnav)",
    )
    p.add_argument("--out", required=True, help="predictions JSON to write")
    p.add_argument("--records", help="also write per-episode records (CSV)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run_command)


def _planners(names: Any) -> list[str]:
    return list(names("planner"))


def resolve_planner(args: argparse.Namespace, default: str | None = None) -> dict[str, Any]:
    """Settle ``args.planner`` against ``--checkpoint`` and return the planner's keyword arguments.

    A run folder names its system in ``config.json``: ``--planner`` may then be omitted and, if given, must
    be that system's planner. A learned planner without a run, or a run given to a planner that takes none,
    is refused before anything is built. Sets this process's torch threads (``--threads``) for the
    learned planners and the environment variable the worker processes start theirs from.

    Raises:
        ConfigError: If the planner and the run disagree, or one is missing.
    """
    import os

    from kgnav.errors import ConfigError
    from kgnav.registry import get, names
    from kgnav.runs import run_folder, run_system

    systems = {name: get("system", name) for name in names("system")}
    learned = {s.planner: s.name for s in systems.values() if s.planner is not None}
    checkpoint = getattr(args, "checkpoint", None)
    if checkpoint is not None:
        recorded = run_system(run_folder(checkpoint))
        if recorded is not None:
            system = systems.get(recorded)
            if system is None or system.planner is None:
                raise ConfigError(
                    "--checkpoint",
                    checkpoint,
                    fix=f"a run of a navigating system: this is a `kgnav train {recorded}` run",
                )
            if args.planner is None:
                args.planner = system.planner
            elif args.planner != system.planner:
                raise ConfigError(
                    "--planner",
                    args.planner,
                    fix=f"--planner {system.planner} (or leave it out): {checkpoint} is a `kgnav train {recorded}` run",
                )
        elif args.planner is None:
            raise ConfigError(
                "--planner", None, fix=f"name the planner: {checkpoint} records no system (no config.json with one)"
            )
        if args.planner not in learned:
            raise ConfigError("--checkpoint", checkpoint, fix=f"leave it out: --planner {args.planner} takes no run")
    if args.planner is None:
        if default is None:
            raise ConfigError("--planner", None, fix=f"one of {', '.join(names('planner'))}, or --checkpoint RUN")
        args.planner = default
    needs = getattr(get("planner", args.planner), "needs", None)
    kinds = getattr(needs, "kinds", ())
    if kinds and args.env in BUILT_IN_KINDS and args.env not in kinds:  # before the environment is built
        raise ConfigError(
            "--env", args.env, fix=f"--planner {args.planner} acts on {' or '.join(kinds)} tasks: --env {kinds[0]}"
        )
    if args.planner in learned and checkpoint is None:
        raise ConfigError(
            "--checkpoint",
            None,
            fix=f"a run folder of `kgnav train {learned[args.planner]}`: --planner {args.planner} runs a trained model",
        )
    if checkpoint is None:
        return {}
    from kgnav.nn.checkpoint import inspect_run

    name = learned[args.planner]  # the run's files are checked here, before an environment is built
    inspect_run(checkpoint, what=f"`kgnav train {name}` run", system=name, allow_partial=args.allow_partial)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)  # worker processes start torch with this many threads
    import torch

    torch.set_num_threads(args.threads)
    return {"checkpoint": checkpoint, "device": args.device, "allow_partial": args.allow_partial}


def _env_kwargs(args: argparse.Namespace, episodes: int | None = None) -> dict[str, Any]:
    kw: dict[str, Any] = {}
    if args.env in SCAN_ENVS:
        kw.update(split=args.split, connectivity=args.connectivity, annotations=args.annotations, objects=args.objects)
    elif args.env == "grid":
        kw.update(episode_seed=args.seed, episodes=episodes or 100)
        if args.world is not None:
            kw["world"] = args.world
        if args.appearance_seed is not None:
            from kgnav.envs.grid_images import ImageConfig

            kw.update(appearance_seed=args.appearance_seed, images=ImageConfig(variants=4))
        if args.miss_rate or args.confusion_rate:
            from kgnav.errors import ConfigError

            raise ConfigError(
                "--miss-rate/--confusion-rate",
                args.miss_rate or args.confusion_rate,
                fix="detector noise applies to labelled graph environments, not grid worlds",
            )
        if getattr(args, "max_hops", None) is not None:
            from kgnav.errors import ConfigError

            raise ConfigError("--max-hops", args.max_hops, fix="a walking budget in edges is for graph envs")
        if args.max_steps is not None:
            kw["max_steps"] = args.max_steps
        return kw
    else:
        kw.update(seed=args.seed, episodes=episodes or 100)
        if args.env == "asknav":
            kw["split"] = args.split
    if args.actions == "subgoal" and args.env != "objectnav":
        from kgnav.errors import ConfigError

        raise ConfigError("--actions", "subgoal", fix="subgoal is objectnav's layout; graph envs take global or local")
    if args.actions != "global":
        kw["actions"] = args.actions
    if getattr(args, "local_map", None) is not None:
        if args.actions != "subgoal":
            from kgnav.errors import ConfigError

            raise ConfigError("--local-map", args.local_map, fix="--local-map goes with --actions subgoal")
        kw["local_map"] = args.local_map
    if args.env != "grid" and (args.world is not None or args.appearance_seed is not None):
        from kgnav.errors import ConfigError

        raise ConfigError(
            "--world/--appearance-seed",
            args.world or args.appearance_seed,
            fix="these choose grid worlds and their renders: use them with --env grid",
        )
    if args.max_steps is not None:
        kw["max_steps"] = args.max_steps
    if getattr(args, "max_hops", None) is not None:
        if args.env == "objectnav":
            from kgnav.errors import ConfigError

            raise ConfigError("--max-hops", args.max_hops, fix="a walking budget in edges is for graph envs")
        kw["max_hops"] = args.max_hops
    if args.env == "objectnav":
        noise = _segmentation(args)
        if noise is not None:
            kw["noise"] = noise
    elif getattr(args, "segmentation", None) is not None:
        from kgnav.errors import ConfigError

        raise ConfigError(
            "--segmentation", args.segmentation, fix="it sets objectnav's labels: use it with --env objectnav"
        )
    elif args.miss_rate or args.confusion_rate:
        from kgnav.envs import DetectorNoise

        kw["noise"] = DetectorNoise(args.miss_rate, args.confusion_rate)
    return kw


def _segmentation(args: argparse.Namespace) -> Any:
    """Objectnav's :class:`~kgnav.envs.segmentation.SegmentationNoise` from the flags (``None``: true labels)."""
    from dataclasses import replace

    from kgnav.envs.segmentation import SegmentationNoise

    rates = {k: v for k, v in (("miss", args.miss_rate), ("confusion", args.confusion_rate)) if v}
    if getattr(args, "segmentation", None) == "noisy":
        return replace(SegmentationNoise(), **rates)
    if rates:  # the rates asked for, and no other error
        return SegmentationNoise(**{"confusion": 0.0, "flip": 0.0, "miss": 0.0, **rates})
    return None


def format_rows(rows: dict[str, dict[str, float]]) -> str:
    """A text table: one row per name, one column per metric (fractions in %, lengths in m)."""
    cols = [c for c in SHOWN if any(c in r for r in rows.values())]
    head = ["planner", *[c.upper() for c in cols]]
    body = [[name, *[_fmt(c, r.get(c)) for c in cols]] for name, r in rows.items()]
    widths = [max(len(x[k]) for x in [head, *body]) for k in range(len(head))]
    lines = [
        "  ".join(x[k].rjust(widths[k]) if k else x[k].ljust(widths[k]) for k in range(len(x))) for x in [head, *body]
    ]
    legend = "SR, SPL, OSR, RGS, RGSPL, RSR in %; NE, TL in m; steps per episode; PR a ratio"
    if "sr_far" in cols:  # grid worlds: SR is SF-ODNav's OSR (stay within 3 cells of the goal)
        legend = "SR: SF-ODNav's OSR, over all pairs; SR_FAR: over starts outside the goal's 3 cells; " + legend
    return "\n".join(lines) + f"\n({legend})"


def _fmt(col: str, value: float | None) -> str:
    if value is None:
        return "-"
    if col in ("ne", "tl", "path_ratio"):
        return f"{value:.2f}"
    return f"{value:.1f}" if col == "steps" else f"{100 * value:.1f}"


def run_command(args: argparse.Namespace) -> int:
    """Run, write predictions (and scenes for houses), print the means."""
    from kgnav.eval.runner import RunSpec, run

    planner_kwargs = resolve_planner(args)
    spec = RunSpec(
        args.env,
        args.planner,
        _env_kwargs(args, args.episodes),
        planner_kwargs,
        seed=args.seed,
        wrappers=tuple(args.wrapper),
        lockstep=args.lockstep,
    )
    if args.env == "grid" and not args.quiet:
        renders = (
            f"held-out renders of appearance seed {args.appearance_seed} (4 variants)"
            if args.appearance_seed is not None
            else "the training renders (appearance seed 0); --appearance-seed N for held-out ones"
        )
        print(f"grid: {renders}", file=sys.stderr)
    start = time.perf_counter()
    result = run(spec, episodes=args.episodes, workers=args.workers, ray=args.ray, quiet=args.quiet)
    elapsed = time.perf_counter() - start
    out = result.write_predictions(args.out)
    if args.records:
        result.records.to_csv(args.records, index=False)
    print(format_rows({args.planner: result.summary}))
    print(f"{len(result.predictions)} episodes in {elapsed:.1f} s -> {out}")
    if args.env in HOUSE_ENVS:
        from kgnav.envs.export import export_tasks
        from kgnav.eval.runner import environment

        folder = out.with_suffix(".scenes")
        paths = export_tasks(environment(spec).unwrapped.tasks, list(result.records["episode"]), folder)
        objects = f" --objects {paths['objects']}" if args.env == "house" else ""
        print(
            f"scenes -> {folder}; score with: kgnav eval --connectivity {paths['connectivity']} "
            f"--annotations {paths['annotations']}{objects} --predictions {out}"
        )
    return 0
