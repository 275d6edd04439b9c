"""``train(config, out)`` for AZHP: the shared loop (:mod:`kgnav.train.azhp`), then the evaluation asked for."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems.common import Run

from .config import Config

__all__ = ["train"]


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) AZHP into ``out``, then score ``config.eval``'s splits.

    Raises:
        ConfigError: If an evaluation split does not exist (checked before training), or the run is another
            system's.
    """
    from kgnav.train.azhp import TrainSpec
    from kgnav.train.azhp import train as train_azhp

    from .evaluate import check_eval_splits, evaluate_run

    check_eval_splits(config.env, list(config.eval))  # before training, not after it
    env_kwargs: dict[str, Any] = (
        {"split": config.split} if config.env != "house" else {"seed": config.seed, "episodes": config.episodes}
    )
    spec = TrainSpec(
        config.env,
        env_kwargs,
        iterations=config.iterations,
        minutes=config.minutes,
        seed=config.seed,
        pretrain_iterations=config.pretrain_iterations,
        device=config.device,
        threads=config.threads,
        processes=config.processes,
        extend=config.extend,
        snapshot_every=config.snapshot_every,
    )
    run = Run(Path(out), train_azhp(config.model, spec, out, quiet=config.quiet))
    if config.eval:
        run.evaluation = evaluate_run(
            out,
            config.env,
            list(config.eval),
            config.eval_episodes,
            config.workers,
            config.seed,
            config.quiet,
            allow_partial=not run.complete,
        )
    return run
