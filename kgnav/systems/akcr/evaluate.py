"""Evaluating AKCR-AH runs on ASKNAV's evaluation splits, batched, and the table of its Fig. 5 analogue.

:func:`evaluate_akcr` runs a trained model greedily (a_t = argmax p_t, Sec. 3.3) on every episode of a
split in lock-step batches, in the local layout, with the assistant (AKCR-AH's four rules, B0 = 10) when
the variant asks; it returns one record per episode: SR, RSR, NE, steps, asks in total and per rule.
:func:`results_table` gathers the runs of a ``experiments/akcr/tables.py`` folder and the frontier and
knowledge planners on the same episodes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.envs.assistant import RULES
from kgnav.envs.vector import NavVectorEnv
from kgnav.systems.akcr.model import AKCR_VARIANTS
from kgnav.systems.akcr.policy import AKCRPolicy, load_akcr

__all__ = ["EVAL_SPLITS", "evaluate_akcr", "planner_records", "results_table"]

EVAL_SPLITS = ("val_seen", "val_unseen")


def evaluate_akcr(
    checkpoint: str | Path,
    split: str = "val_seen",
    episodes: int | None = None,
    *,
    batch: int = 100,
    seed: int = 0,
    ask: bool | None = None,
    device: str = "cpu",
    env: dict[str, Any] | None = None,
    allow_partial: bool = False,
) -> list[dict[str, float]]:
    """One record per episode of ``split`` (the first ``episodes`` of it).

    Args:
        checkpoint: A ``kgnav train akcr`` run folder.
        split: ``val_seen``, ``val_unseen`` (or ``train``).
        episodes: How many of the split's episodes (``None``: all).
        batch: Episodes in lock-step.
        seed: Reset seed of episode ``i`` is ``seed + i``.
        ask: Wrap the envs with the assistant (default: as the variant was trained).
        device: ``"cpu"`` or ``"cuda"``.
        env: Extra ``make_asknav`` arguments (e.g. the house ``seed``).
        allow_partial: Evaluate a run that has not finished its budget.
    """
    from kgnav.metrics import episode_metrics

    model, _ = load_akcr(checkpoint, device=device, allow_partial=allow_partial)
    asks = model.config.ask if ask is None else ask
    kwargs = {"split": split, "episodes": episodes, "actions": "local", **(env or {})}
    wrappers = ("assistant",) if asks else ()
    venv = NavVectorEnv.make("asknav", batch, env_kwargs=kwargs, wrappers=wrappers)
    total = int(venv.envs[0].unwrapped.num_episodes)  # type: ignore[attr-defined]
    policy = AKCRPolicy(model)
    records: list[dict[str, float]] = []
    from kgnav.envs.rollout import run_episodes

    with torch.no_grad():
        external = model.external_features()
        for first in range(0, total, batch):
            chunk = [(i, seed + i) for i in range(first, min(total, first + batch))]
            texts: list[str] = [""] * len(chunk)

            def start(slot: int, observation: Any, info: dict[str, Any], texts: list[str] = texts) -> None:
                texts[slot] = str(info["task"].instruction)

            begun = [False]

            def decide(
                slots: list[int],
                observations: list[Any],
                infos: list[dict[str, Any]],
                texts: list[str] = texts,
                begun: list[bool] = begun,
            ) -> tuple[list[int], Any]:
                if not begun[0]:
                    policy.begin(texts, external)
                    begun[0] = True
                logits = policy.step(slots, observations)["logits"]
                venv.set_policy_probs(slots, torch.softmax(logits, dim=-1).cpu().numpy())
                return logits.argmax(-1).tolist(), None

            traces, _ = run_episodes(venv, chunk, start, decide)
            for (episode, _), trace in zip(chunk, traces, strict=True):
                final = trace.final
                row = {"episode": float(episode), **episode_metrics(final["episode"])}
                row["asks"] = float(final.get("asks", 0))
                counts = final.get("ask_counts", {})
                row |= {f"ask_{rule}": float(counts.get(rule, 0)) for rule in RULES}
                records.append(row)
    return records


def planner_records(planner: str, split: str, episodes: int, assistant: bool, seed: int = 0) -> list[dict[str, float]]:
    """Records of a registered planner on the same episodes (global layout), with or without the assistant."""
    from kgnav.eval.runner import RunSpec, run

    spec = RunSpec(
        "asknav",
        planner,
        {"split": split, "episodes": episodes},
        seed=seed,
        wrappers=("assistant",) if assistant else (),
    )
    frame = run(spec, episodes=episodes, quiet=True).records
    for rule in ("asks", *(f"ask_{r}" for r in RULES)):
        if rule not in frame:
            frame[rule] = 0.0
    out: list[dict[str, float]] = frame.to_dict("records")
    return out


def _summary(records: list[dict[str, float]]) -> dict[str, float]:
    keys = ("sr", "rsr", "ne", "asks", *(f"ask_{r}" for r in RULES))
    return {k: float(np.mean([r[k] for r in records])) for k in keys}


def results_table(out: str | Path, variants: list[str], seeds: int, episodes: int) -> dict[str, Any]:
    """Per agent and split, each metric's values over seeds (planners: one value, deterministic).

    Variants that ask are also evaluated without the assistant (their policy's own success: autonomy).
    """
    import json

    folder = Path(out)
    rows: dict[str, Any] = {}
    for variant in variants:
        asks = AKCR_VARIANTS[variant]["ask"]
        for help_at_eval in (True, False) if asks else (False,):
            name = variant if help_at_eval == asks else f"{variant}, no help at evaluation"
            rows[name] = {}
            for split in EVAL_SPLITS:
                per_seed = []
                for s in range(seeds):
                    run = folder / f"{variant}-s{s}"
                    cache = run / f"eval_{split}{'' if help_at_eval == asks else '_nohelp'}.json"
                    if cache.is_file():
                        summary = json.loads(cache.read_text())
                    else:
                        summary = _summary(evaluate_akcr(run, split, episodes, ask=help_at_eval))
                        cache.write_text(json.dumps(summary))
                    per_seed.append(summary)
                rows[name][split] = {k: [p[k] for p in per_seed] for k in per_seed[0]}
    for planner in ("frontier", "knowledge"):
        for assistant in (False, True):
            name = f"{planner}{' + assistant' if assistant else ''}"
            rows[name] = {}
            for split in EVAL_SPLITS:
                cache = folder / f"{planner}{'-ask' if assistant else ''}_{split}.json"
                if cache.is_file():
                    summary = json.loads(cache.read_text())
                else:
                    summary = _summary(planner_records(planner, split, episodes, assistant))
                    cache.write_text(json.dumps(summary))
                rows[name][split] = {k: [v] for k, v in summary.items()}
    return rows
