"""``kgnav train azhp`` / ``sfodnav`` / ``akcr`` / ``hspnav`` / ``smcn``: train (or resume) a learned system."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from kgnav.cli.args import count, fraction, number, positive
from kgnav.cli.limits import MAX_EPISODES

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``train``."""
    p = sub.add_parser("train", help="train a learned planner (azhp, sfodnav, akcr, hspnav) or map completion (smcn)")
    models = p.add_subparsers(dest="model", metavar="MODEL", required=True)
    a = models.add_parser(
        "azhp",
        help="AZHP: zone-aware hierarchical planner (CVPR 2023)",
        description="Train AZHP with imitation, auxiliary zone losses and hierarchical RL; "
        "resumes from OUT/checkpoint.pt.",
    )
    a.add_argument("--env", default="reverie", choices=["reverie", "r2r", "house"], help="training environment")
    a.add_argument("--split", default="train", help="annotation split on real scans (default train)")
    a.add_argument(
        "--variant",
        default="full",
        choices=["base", "heuristic", "ssm", "szp", "full"],
        help="Table 4 row: base (Base-Net), heuristic (#1), ssm (#2), szp (#3), full (#4)",
    )
    a.add_argument("--iterations", type=count(1), default=200, help="update budget of fine-tuning (default 200)")
    a.add_argument(
        "--pretrain-iterations",
        type=count(0),
        default=0,
        help="updates of single-step pre-training first (batches of 64; default 0)",
    )
    a.add_argument("--minutes", type=positive, help="a wall-clock cap on training (default: none)")
    a.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    a.add_argument("--threads", type=count(1), default=1, help="torch threads on CPU (default 1; per process)")
    a.add_argument(
        "--processes",
        type=count(1),
        default=1,
        help="data-parallel training processes, each stepping batch / N episodes of every update, "
        "gradients averaged (gloo on CPU; with --device cuda one GPU each; default 1)",
    )
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--ratio", type=number(0.0, 1.0, strict=True), help="zone ratio (eq. 5; default 0.3)")
    a.add_argument("--thr-d", type=positive, help="SZP distance threshold in m (eq. 6; default 6)")
    a.add_argument("--dim", type=count(1), help="D_h (default 128)")
    a.add_argument("--batch", type=count(1), help="episodes per update (default 8)")
    a.add_argument("--lr", type=positive, help="learning rate (default 3e-4)")
    a.add_argument(
        "--move-to-centre",
        action="store_true",
        help="move to a selected zone's centre first (the paper's text; default: masking only)",
    )
    a.add_argument(
        "--episodes", type=count(1, MAX_EPISODES), default=2000, help="house episodes to train on (env house)"
    )
    a.add_argument("--out", required=True, help="run folder (checkpoint.pt, log.csv, config.json)")
    a.add_argument(
        "--eval", nargs="*", metavar="SPLIT", help="after training, score these splits (e.g. val_seen val_unseen)"
    )
    a.add_argument("--eval-episodes", type=count(1), help="at most this many episodes per split, evenly spaced over it")
    a.add_argument("--workers", type=count(1), default=2, help="processes for evaluation")
    a.add_argument("--quiet", action="store_true")
    a.add_argument(
        "--extend",
        action="store_true",
        help="resume OUT with a larger --iterations than its budget (default: a different budget is refused)",
    )
    a.set_defaults(handler=run_azhp)
    _add_sfodnav(models)
    _add_akcr(models)
    _add_smcn(models)
    _add_hspnav(models)


def _add_hspnav(models: Any) -> None:
    h = models.add_parser(
        "hspnav",
        help="HSPNav: Double DQN over local-map sub-goals with the object graph",
        description="Train HSPNav's sub-goal Q-network (eq. 1, Double DQN) on objectnav's "
        "training houses in the subgoal layout; resumes from OUT/checkpoint.pt.",
    )
    h.add_argument("--variant", default="full", choices=["full", "no-gsp"], help="with or without the GSP branch")
    h.add_argument("--gt-semantics", action="store_true", help="true labels (the paper's +GT) instead of noise")
    h.add_argument("--iterations", type=count(1), default=2000, help="update budget (default 2000)")
    h.add_argument("--envs", type=count(1), default=4, help="episodes stepped per update (default 4)")
    h.add_argument(
        "--map-size", type=count(8), default=64, help="Q-map side M at 0.1 m (the paper's 128 at 0.05 m; 64)"
    )
    h.add_argument("--dim", type=count(1), default=64, help="token / node width d (default 64)")
    h.add_argument(
        "--map-blocks",
        type=count(0),
        default=1,
        help="self-attention layers over the map tokens (default 1; 0: the encoder's 1.5 m view only)",
    )
    h.add_argument(
        "--goal-input",
        default="mask",
        choices=["mask", "tiled", "token"],
        help="how the goal enters the map encoder: its one-hot tiled over the map and a channel of "
        "its cells (mask, default), the one-hot only (tiled: the authors'), or the tokens only",
    )
    h.add_argument("--episodes", type=count(1, MAX_EPISODES), default=2000, help="training episodes (default 2000)")
    h.add_argument(
        "--teacher",
        type=count(0),
        default=0,
        metavar="N",
        help="regress the Q-map on the privileged teacher's values for the first N updates "
        "(DAgger), then Double DQN (default 0: Double DQN from scratch)",
    )
    h.add_argument(
        "--teacher-target",
        default="advantage",
        choices=["advantage", "values"],
        help="regress each state's mean value and each pixel's offset from it (advantage, default) "
        "or the values themselves",
    )
    h.add_argument(
        "--augment",
        action="store_true",
        help="with --teacher: turn each regressed state and its values by a random symmetry of the "
        "square about the robot (the 8 turns and mirrors; --variant no-gsp only)",
    )
    h.add_argument(
        "--eps-start", type=fraction, default=1.0, help="ε where Double DQN starts (default 1.0; lower after --teacher)"
    )
    h.add_argument("--seed", type=int, default=0, help="seed of the network, the episodes and the schedule")
    h.add_argument("--minutes", type=positive, help="a wall-clock cap on training (default: none)")
    h.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    h.add_argument("--threads", type=count(1), help="torch threads on CPU (default: torch's)")
    h.add_argument("--out", required=True, help="run folder (checkpoint.pt, log.csv, config.json)")
    h.add_argument("--quiet", action="store_true")
    h.add_argument(
        "--extend",
        action="store_true",
        help="resume OUT with a larger --iterations than its budget (default: a different budget is refused)",
    )
    h.set_defaults(handler=run_hspnav)


def run_hspnav(args: argparse.Namespace) -> int:
    """Train HSPNav's Q-network."""
    from kgnav.nn.hspnav import HSPNavConfig
    from kgnav.train.hspnav import HSPNavRun, train_hspnav

    model = HSPNavConfig(
        map_size=args.map_size,
        dim=args.dim,
        gsp=args.variant == "full",
        map_blocks=args.map_blocks,
        goal_input=args.goal_input,
    )
    run = HSPNavRun(
        model=model,
        envs=args.envs,
        episodes=args.episodes,
        seed=args.seed,
        gt_semantics=args.gt_semantics,
        teacher=args.teacher,
        teacher_target=args.teacher_target,
        eps_start=args.eps_start,
        augment=args.augment,
    )
    summary = train_hspnav(
        run,
        args.out,
        iterations=args.iterations,
        seed=args.seed,
        device=args.device,
        minutes=args.minutes,
        quiet=args.quiet,
        extend=args.extend,
        threads=args.threads,
    )
    print(
        json.dumps({k: summary[k] for k in ("iterations", "budget", "complete", "elapsed_s", "env_steps", "episodes")})
    )
    return 0


def _add_smcn(models: Any) -> None:
    m = models.add_parser(
        "smcn",
        help="HSPNav's semantic map completion network on objectnav houses",
        description="Generate completion samples (random walks in objectnav's training houses, "
        "the last 5 frames observed), train the SMCN on them, then score it against the "
        "floor and nearest-label fills on held-out houses (OUT/table.json).",
    )
    m.add_argument("--iterations", type=count(1), default=1100, help="update budget (default 1100)")
    m.add_argument("--batch", type=count(1), default=32, help="samples per update (default 32)")
    m.add_argument("--width", type=count(1), default=16, help="channels of the first stage (SSCNav: 64; default 16)")
    m.add_argument("--blocks", type=count(1), default=1, help="residual blocks per stage (default 1)")
    m.add_argument("--train-houses", type=count(1), default=500, help="training houses (x 100 samples; default 500)")
    m.add_argument("--test-houses", type=count(1), default=40, help="held-out houses scored (default 40)")
    m.add_argument(
        "--class-weight",
        default="sqrt",
        choices=["sqrt", "none"],
        help="cross-entropy weights: f_c^-1/2 or none (default sqrt)",
    )
    m.add_argument("--seed", type=int, default=0, help="seed of the network and the batch order")
    m.add_argument("--minutes", type=positive, help="a wall-clock cap on training (default: none)")
    m.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    m.add_argument("--threads", type=count(1), help="torch threads on CPU (default: torch's)")
    m.add_argument("--out", required=True, help="run folder (checkpoint.pt, log.csv, data.json, table.json)")
    m.add_argument("--no-eval", action="store_true", help="skip the held-out table")
    m.add_argument("--quiet", action="store_true")
    m.add_argument(
        "--extend",
        action="store_true",
        help="resume OUT with a larger --iterations than its budget (default: a different budget is refused)",
    )
    m.set_defaults(handler=run_smcn)


def run_smcn(args: argparse.Namespace) -> int:
    """Train the completion network, then score it on held-out houses."""
    from kgnav.nn.smcn import SMCNConfig
    from kgnav.train.smcn import SMCNRun, completion_table, train_smcn

    run = SMCNRun(
        model=SMCNConfig(width=args.width, blocks=args.blocks),
        train_houses=args.train_houses,
        batch=args.batch,
        class_weight=args.class_weight,
        category_houses=min(100, args.train_houses),
    )
    summary = train_smcn(
        run,
        args.out,
        iterations=args.iterations,
        seed=args.seed,
        device=args.device,
        minutes=args.minutes,
        quiet=args.quiet,
        extend=args.extend,
        threads=args.threads,
    )
    print(
        json.dumps(
            {
                k: round(summary[k], 1) if isinstance(summary[k], float) else summary[k]
                for k in ("iterations", "budget", "complete", "elapsed_s", "data_seconds")
            }
        )
    )
    if not args.no_eval:
        table = completion_table(
            args.out, test_houses=args.test_houses, device=args.device, allow_partial=_partial(summary)
        )
        print(
            f"held-out houses: {table['test_houses']} ({table['samples']} samples, "
            f"{100 * table['observed_fraction']:.1f} % of cells observed)"
        )
        print(f"{'method':>22}  unobserved acc  unobserved mIoU  all acc  all mIoU")
        for r in table["rows"]:
            print(
                f"{r['method']:>22}  {100 * r['unobserved_acc']:14.1f}  {100 * r['unobserved_miou']:15.1f}"
                f"  {100 * r['all_acc']:7.1f}  {100 * r['all_miou']:8.1f}"
            )
    return 0


def _add_akcr(models: Any) -> None:
    k = models.add_parser(
        "akcr",
        help="AKCR-AH: knowledge GCNs, room reasoning, memory transformer, assistant",
        description="Train AKCR-AH (or an ablation, or VNLA-Direct) on ASKNAV's training houses "
        "with student forcing and the assistant; resumes from OUT/checkpoint.pt; then "
        "`kgnav run --env asknav --planner akcr --checkpoint OUT`.",
    )
    k.add_argument(
        "--variant",
        default="AK",
        choices=["AK", "NQ", "NK", "NQK", "vnla-direct"],
        help="AK (full), NQ (never asks), NK (no knowledge), NQK (neither), vnla-direct (default AK)",
    )
    k.add_argument("--iterations", type=count(1), default=400, help="update budget (default 400)")
    k.add_argument("--batch", type=count(1), default=32, help="episodes per update (the paper's 100; default 32)")
    k.add_argument("--hidden", type=count(1), help="D_h (default 512, the paper's)")
    k.add_argument("--episodes", type=count(1, MAX_EPISODES), help="training episodes (default: the split's 12,000)")
    k.add_argument("--seed", type=int, default=0, help="seed of the model and the episode order")
    k.add_argument("--house-seed", type=int, default=0, help="seed of the houses (the env's)")
    k.add_argument("--knowledge", default="", help="shared knowledge folder (default: $KGNAV_DATA/knowledge)")
    k.add_argument("--minutes", type=positive, help="a wall-clock cap on training (default: none)")
    k.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    k.add_argument("--threads", type=count(1), default=1, help="torch threads on CPU (default 1)")
    k.add_argument("--out", required=True, help="run folder (checkpoint.pt, log.csv, model.pt)")
    k.add_argument("--eval", nargs="*", metavar="SPLIT", help="then score these splits (val_seen val_unseen)")
    k.add_argument("--eval-episodes", type=count(1), help="at most this many episodes per split")
    k.add_argument("--quiet", action="store_true")
    k.add_argument(
        "--extend",
        action="store_true",
        help="resume OUT with a larger --iterations than its budget (default: a different budget is refused)",
    )
    k.set_defaults(handler=run_akcr)


def run_akcr(args: argparse.Namespace) -> int:
    """Train AKCR-AH, then optionally evaluate it."""
    from dataclasses import replace

    from kgnav.envs.tasks import ASKNAV_SPLITS
    from kgnav.errors import ConfigError
    from kgnav.nn.akcr import AKCRConfig
    from kgnav.train.akcr import AKCRRun, train_akcr

    for split in args.eval or ():  # before training, not after it
        if split not in ASKNAV_SPLITS:
            raise ConfigError("--eval", split, fix=f"one of ASKNAV's splits: {', '.join(ASKNAV_SPLITS)}")
    model = AKCRConfig(variant=args.variant)
    if args.hidden:
        model = replace(model, hidden=args.hidden)
    run = AKCRRun(
        model=model,
        env={"split": "train", "episodes": args.episodes, "seed": args.house_seed},
        batch=args.batch,
        knowledge=args.knowledge,
    )
    summary = train_akcr(
        run,
        args.out,
        iterations=args.iterations,
        seed=args.seed,
        device=args.device,
        threads=args.threads,
        minutes=args.minutes,
        quiet=args.quiet,
        extend=args.extend,
    )
    print(
        json.dumps({k: summary[k] for k in ("iterations", "budget", "complete", "elapsed_s", "env_steps", "episodes")})
    )
    partial = _partial(summary) if args.eval else False
    for split in args.eval or ():
        from kgnav.eval.akcr import evaluate_akcr

        records = evaluate_akcr(
            args.out,
            split,
            args.eval_episodes,
            env={"seed": args.house_seed},
            device=args.device,
            allow_partial=partial,
        )
        means = {k: sum(r[k] for r in records) / len(records) for k in ("sr", "rsr", "ne", "asks")}
        (Path(args.out) / f"eval_{split}.json").write_text(json.dumps(means, indent=1))
        print(split, json.dumps(means))
    return 0


def _add_sfodnav(models: Any) -> None:
    from kgnav.graph.grid_layouts import LAYOUTS, REGIONS

    s = models.add_parser(
        "sfodnav",
        help="SF-ODNav: successor-feature navigation in image grid worlds",
        description="Train SF-ODNav's encoder (reconstruction, siamese, contrastive losses), "
        "then its successor-feature layers; writes OUT/model.pt for `kgnav run --planner "
        "sfodnav --checkpoint OUT`. Stages resume from OUT/encoder and OUT/sf.",
    )
    s.add_argument(
        "--variant",
        default="sfodnav",
        help="Table I row: sfodnav, no-recon, no-siamese, no-contrastive, no-multistep, no-perturbation, "
        "dsfn, dsfn-siamese (default sfodnav)",
    )
    s.add_argument("--world", default="env1", choices=[*LAYOUTS, *REGIONS], help="world or region (default env1)")
    s.add_argument(
        "--encoder-worlds",
        nargs="+",
        choices=[*LAYOUTS, *REGIONS],
        help="train the encoder on these worlds instead (Fig. 5)",
    )
    s.add_argument("--encoder-iterations", type=count(1), default=1500, help="encoder updates (default 1500)")
    s.add_argument("--sf-iterations", type=count(1), default=3000, help="successor-feature updates (default 3000)")
    s.add_argument("--encoder-from", help="reuse the encoder of this run (no encoder training)")
    s.add_argument("--sf-from", help="start the SF layers from this run's (pre-trained SF layers, Fig. 4)")
    s.add_argument("--variants", type=count(1), default=4, help="appearance variants per state (default 4)")
    s.add_argument("--appearance-seed", type=int, default=0, help="appearance seed of the training renders")
    s.add_argument("--sigma", type=number(0.0), help="eq. 8's noise std on unit-norm phi (default 0.02)")
    s.add_argument("--gamma", type=number(0.0, 1.0, strict=True), help="discount (default 0.95)")
    s.add_argument("--drop-near", type=count(0), help="drop 'unachievable' pairs within this many steps (checked rule)")
    s.add_argument("--minutes", type=positive, help="a wall-clock cap per stage (default: none)")
    s.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    s.add_argument("--threads", type=count(1), default=1, help="torch threads on CPU (default 1)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True, help="run folder")
    s.add_argument(
        "--eval",
        action="store_true",
        help="score every (start, goal) pair on a held-out appearance seed (OUT/eval.json)",
    )
    s.add_argument("--eval-appearance", type=int, default=1000, help="appearance seed of the evaluation renders")
    s.add_argument("--quiet", action="store_true")
    s.add_argument(
        "--extend",
        action="store_true",
        help="resume OUT with a larger --iterations than its budget (default: a different budget is refused)",
    )
    s.set_defaults(handler=run_sfodnav)


def run_sfodnav(args: argparse.Namespace) -> int:
    """Train SF-ODNav, then optionally score every (start, goal) pair."""
    from dataclasses import replace

    from kgnav.envs.grid_images import ImageConfig
    from kgnav.eval.sfodnav import evaluate_sfodnav
    from kgnav.planners.sfodnav_model import SFODNavConfig, load_sfodnav
    from kgnav.train.sfodnav import train_sfodnav

    cfg = SFODNavConfig(
        variant=args.variant,
        world=args.world,
        encoder_worlds=tuple(args.encoder_worlds or ()),
        image=ImageConfig(variants=args.variants),
        appearance_seed=args.appearance_seed,
        drop_near=args.drop_near,
    )
    sf = {k: v for k, v in {"sigma": args.sigma, "gamma": args.gamma}.items() if v is not None}
    if sf:
        cfg = replace(cfg, sf=replace(cfg.sf, **sf))
    summary = train_sfodnav(
        cfg,
        args.out,
        encoder_iterations=args.encoder_iterations,
        sf_iterations=args.sf_iterations,
        seed=args.seed,
        device=args.device,
        threads=args.threads,
        minutes=args.minutes,
        encoder_from=args.encoder_from,
        sf_from=args.sf_from,
        quiet=args.quiet,
        extend=args.extend,
    )
    print(json.dumps({k: summary[k] for k in ("encoder", "sf", "model") if k in summary}))
    if args.eval:
        model = load_sfodnav(args.out, allow_partial=_partial(summary))
        result = evaluate_sfodnav(model, args.world, cfg, appearance_seed=args.eval_appearance)
        (Path(args.out) / "eval.json").write_text(json.dumps(result, indent=1))
        print(json.dumps(result))
    return 0


def run_azhp(args: argparse.Namespace) -> int:
    """Train, then optionally evaluate through the runner and kgnav eval's scorer."""
    from kgnav.nn.azhp import AZHPConfig
    from kgnav.train.azhp import TrainSpec, train

    overrides = {
        k: v
        for k, v in {
            "ratio": args.ratio,
            "thr_d": args.thr_d,
            "dim": args.dim,
            "batch": args.batch,
            "lr": args.lr,
        }.items()
        if v is not None
    }
    config = AZHPConfig(variant=args.variant, move_to_centre=args.move_to_centre, **overrides)
    env_kwargs: dict[str, Any] = (
        {"split": args.split} if args.env != "house" else {"seed": args.seed, "episodes": args.episodes}
    )
    spec = TrainSpec(
        args.env,
        env_kwargs,
        iterations=args.iterations,
        minutes=args.minutes,
        seed=args.seed,
        pretrain_iterations=args.pretrain_iterations,
        device=args.device,
        threads=args.threads,
        processes=args.processes,
        extend=args.extend,
    )
    check_eval_splits(args.env, args.eval or [])  # before training, not after it
    summary = train(config, spec, args.out, quiet=args.quiet)
    print(json.dumps(summary))
    if args.eval:
        results = evaluate_run(
            args.out,
            args.env,
            args.eval,
            args.eval_episodes,
            args.workers,
            args.seed,
            args.quiet,
            allow_partial=_partial(summary),
        )
        print(json.dumps(results, indent=1))
    return 0


HOUSE_EVAL_SPLIT = "val"
"""The one evaluation split of procedural houses: held-out houses (seed ``10_000 + --seed``)."""
HOUSE_EVAL_EPISODES = 200
"""Episodes scored on :data:`HOUSE_EVAL_SPLIT` when ``--eval-episodes`` is not given."""


def check_eval_splits(env: str, splits: list[str]) -> None:
    """Refuse, before any training, an evaluation split the environment does not have.

    Raises:
        ConfigError: If a split is not ``val`` on houses, or has no annotation file on real scans.
    """
    from kgnav.errors import ConfigError

    for split in splits:
        if env == "house":
            if split != HOUSE_EVAL_SPLIT:
                raise ConfigError(
                    "--eval",
                    split,
                    fix=f"env house has one evaluation split, {HOUSE_EVAL_SPLIT} (held-out houses; "
                    f"--eval-episodes N, default {HOUSE_EVAL_EPISODES})",
                )
            continue
        from kgnav.envs import vln_paths

        _, annotations, _ = vln_paths(env, split, None, None, None)
        if not annotations.is_file():
            raise ConfigError(
                "--eval", split, fix=f"a split with an annotation file ({annotations} does not exist), e.g. val_seen"
            )


def _partial(summary: dict[str, Any]) -> bool:
    """Whether a run just trained stopped short of its budget (it is then evaluated, with a word)."""
    complete = bool(summary.get("complete", True)) and all(
        part.get("complete", True) for part in summary.values() if isinstance(part, dict)
    )
    if not complete:
        print("evaluating an incomplete run (its budget was cut): read its numbers as such", file=sys.stderr)
    return not complete


def evaluate_run(
    out: str | Path,
    env: str,
    splits: list[str],
    episodes: int | None,
    workers: int,
    seed: int,
    quiet: bool,
    allow_partial: bool = False,
) -> dict[str, dict[str, float]]:
    """Score a run on ``splits``; writes ``eval_<split>.json`` and predictions beside it.

    On houses the split is ``val``: ``episodes`` (default 200) of the held-out houses of seed ``10_000 + seed``.
    """
    import numpy as np

    from kgnav.eval.runner import RunSpec, run, score
    from kgnav.nn.checkpoint import load_model

    folder = Path(out)
    check_eval_splits(env, splits)
    max_steps = load_model(folder, allow_partial=allow_partial).config.max_steps  # the step limit it trained with
    results = {}
    for split in splits:
        kwargs: dict[str, Any] = (
            {"split": split} if env != "house" else {"seed": 10_000 + seed, "episodes": episodes or HOUSE_EVAL_EPISODES}
        )
        kwargs["max_steps"] = max_steps
        planner = {"checkpoint": str(folder), "allow_partial": allow_partial}
        spec = RunSpec(env, "azhp", kwargs, planner, seed=seed)
        chosen: list[int] | None = None
        if episodes is not None:
            from kgnav.eval.runner import environment

            total = environment(spec).unwrapped.num_episodes
            chosen = sorted({int(i) for i in np.linspace(0, total - 1, min(episodes, total))})
        result = run(spec, episodes=chosen, workers=workers, quiet=quiet)
        result.write_predictions(folder / f"predictions_{split}.json")
        result.records.to_csv(folder / f"records_{split}.csv", index=False)
        summary = score(spec, result).summary
        summary["diagnostics"] = {k[5:]: v for k, v in result.summary.items() if k.startswith("diag_")}
        (folder / f"eval_{split}.json").write_text(json.dumps(summary, indent=1))
        results[split] = summary
    return results
