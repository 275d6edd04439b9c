"""``train(config, out)`` for AKCR-AH: student forcing with the assistant on the shared loop, then evaluation."""

from __future__ import annotations

import json
from pathlib import Path

from kgnav.systems.common import Run

from .config import Config

__all__ = ["train"]


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) AKCR-AH into ``out``; then score ``config.eval``'s splits (``eval_<split>.json``)."""
    from kgnav.eval.akcr import evaluate_akcr
    from kgnav.train.akcr import AKCRRun, train_akcr

    env = {"split": "train", "episodes": config.episodes, "seed": config.house_seed}
    run_config = AKCRRun(
        model=config.model,
        env=env,
        batch=config.model.batch,
        knowledge=config.knowledge,
        room_houses=config.room_houses,
    )
    run = Run(Path(out), train_akcr(run_config, out, **config.loop_options()))
    for split in config.eval:
        records = evaluate_akcr(
            out,
            split,
            config.eval_episodes,
            env={"seed": config.house_seed},
            device=config.device,
            allow_partial=not run.complete,
        )
        means = {k: sum(r[k] for r in records) / len(records) for k in ("sr", "rsr", "ne", "asks")}
        (Path(out) / f"eval_{split}.json").write_text(json.dumps(means, indent=1))
        run.evaluation[split] = means
    return run
