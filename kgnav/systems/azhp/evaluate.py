"""AZHP's evaluation of a trained run: the runner on the splits asked for, scored as ``kgnav eval`` scores."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["HOUSE_EVAL_EPISODES", "HOUSE_EVAL_SPLIT", "check_eval_splits", "evaluate_run"]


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
    from kgnav.systems.azhp.model import load_model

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
