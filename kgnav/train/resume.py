"""A run folder's exact resume: the checkpoint (weights + state), snapshots, RNG state and the resume checks."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import (
    STATE,
    WEIGHTS,
    save_checkpoint,
    save_weights,
)
from kgnav.train.spec import Group, Learner, LoopSpec, _learner_meta

__all__ = []


def _check_resume(folder: Path, saved: dict[str, Any], config: dict[str, Any], spec: LoopSpec) -> None:
    """Refuse a resume whose configuration or budget differs from the run's (``spec.extend`` grows it)."""
    if saved.get("run") != _comparable(config):
        mine, theirs = _comparable(config), saved.get("run") or {}
        differs = sorted(_differences(theirs, mine))[:4]
        raise ConfigError(
            "config",
            f"differs from the run's in {', '.join(differs) or 'its layout'}",
            fix=f"use a new --out, or the configuration saved in {folder / 'config.json'}",
        )
    budget = int(saved.get("budget", spec.iterations))
    reached = int(saved.get("state", {}).get("iteration", 0))
    if spec.iterations == budget:
        return
    if spec.extend and spec.iterations > budget:
        return
    if spec.extend:
        fix = f"--extend grows a budget: give more than {budget} updates"
    else:
        fix = (
            f"the run's budget is {budget} updates ({reached} done): resume with --iterations {budget}, or "
            f"--iterations {spec.iterations} --extend to grow it"
        )
    raise ConfigError("iterations", spec.iterations, fix=fix)


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """The dotted paths where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{prefix}{k}.")]
    return [] if a == b else [prefix.rstrip(".") or "the whole"]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("kgnav")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree that was never installed
        return "unknown"


def _comparable(config: dict[str, Any]) -> dict[str, Any]:
    """The configuration a resumed run must repeat (the budget and the cap may grow)."""
    free = ("iterations", "minutes", "checkpoint_every", "pause_at", "extend", "snapshot_every")
    loop = {k: v for k, v in config["loop"].items() if k not in free}
    for key, default in (("processes", 1), ("lr_end", 1.0)):  # runs saved before the option existed resume
        if loop.get(key) == default:
            del loop[key]
    return json.loads(json.dumps({"learner": config["learner"], "loop": loop}, default=str))  # type: ignore[no-any-return]


def _rng_state() -> dict[str, Any]:
    saved: Any = np.random.get_state()  # noqa: NPY002  (the global generator third-party code may draw from)
    name, keys, pos, has_gauss, cached = saved
    legacy = (name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached)  # weights_only loads it
    out: dict[str, Any] = {"torch": torch.get_rng_state(), "python": random.getstate(), "numpy": legacy}
    if torch.cuda.is_available():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def _set_rng(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))  # noqa: NPY002
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _weights_meta(learner: Learner, config: dict[str, Any], state: dict[str, Any], spec: LoopSpec) -> dict[str, Any]:
    """The header of a run's weights: what its loader needs (:mod:`kgnav.nn.checkpoint`)."""
    return {
        "system": config["system"],
        "kgnav": config["kgnav"],
        "config": config["learner"].get("model", {}),
        "run": _comparable(config),
        "iteration": state["iteration"],
        "budget": spec.iterations,
        **_learner_meta(learner),
    }


def _snapshot(folder: Path, learner: Learner, config: dict[str, Any], state: dict[str, Any], spec: LoopSpec) -> None:
    """The weights at this update, kept beside the run (``snapshots/``) for a learning curve."""
    (folder / "snapshots").mkdir(exist_ok=True)
    path = folder / "snapshots" / f"weights-{state['iteration']:06d}.safetensors"
    own = getattr(learner, "snapshot_state", None)  # a learner whose planner loads more than its model
    tensors = own() if callable(own) else learner.model.state_dict()
    save_weights(path, tensors, _weights_meta(learner, config, state, spec))


def _checkpoint(
    folder: Path,
    learner: Learner,
    opt: torch.optim.Optimizer,
    config: dict[str, Any],
    state: dict[str, Any],
    spec: LoopSpec,
    group: Group | None = None,
) -> None:
    mine, rng = learner.state_dict(), _rng_state()
    extra: dict[str, Any] = {}
    if group is not None:  # every process's own state, gathered by the lead
        every: list[Any] = [None] * group.world
        torch.distributed.all_gather_object(every, (mine, rng))
        if group.rank != 0:
            return
        extra = {"learners": [e[0] for e in every], "rngs": [e[1] for e in every]}
    run = _comparable(config)
    meta = _weights_meta(learner, config, state, spec)
    save_weights(folder / WEIGHTS, learner.model.state_dict(), meta)  # first: state.pt commits the update
    save_checkpoint(
        folder / STATE,
        {
            "system": config["system"],
            "optimizer": opt.state_dict(),
            "run": run,
            "budget": spec.iterations,
            "learner": mine,
            "state": dict(state),
            "rng": rng,
            **extra,
        },
    )
