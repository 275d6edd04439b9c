"""``train(config, out)`` for SF-ODNav: the encoder stage, the successor-feature stage, then the evaluation."""

from __future__ import annotations

import json
from pathlib import Path

from kgnav.systems.common import Run, project

from .config import Config

__all__ = ["train"]


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) both stages into ``out``; with ``config.eval`` score every pair (``eval.json``)."""
    from kgnav.eval.sfodnav import evaluate_sfodnav
    from kgnav.planners.sfodnav_model import SFODNavConfig, load_sfodnav
    from kgnav.train.sfodnav import train_sfodnav

    cfg = project(config, SFODNavConfig)
    options = config.loop_options()
    options["sf_iterations"] = options.pop("iterations")
    summary = train_sfodnav(
        cfg,
        out,
        encoder_iterations=config.encoder_iterations,
        encoder_from=config.encoder_from,
        sf_from=config.sf_from,
        **options,
    )
    run = Run(Path(out), summary)
    if config.eval:
        model = load_sfodnav(out, allow_partial=not run.complete)
        result = evaluate_sfodnav(model, config.world, cfg, appearance_seed=config.eval_appearance)
        (Path(out) / "eval.json").write_text(json.dumps(result, indent=1))
        run.evaluation = result
    return run
