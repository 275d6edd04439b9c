"""Training AZHP: imitation + auxiliary zone losses (curriculum), then hierarchical TD actor-critic.

Loss of one episode (AZHP eq. 15, plus RL in the second phase):

    L = λ1 L_zp + λ2 L_zs + λ3 L_nav + L_og + L_ssm  [+ w_RL (L_actor^L + L_critic^L + L_actor^H + L_critic^H)]

- L_nav (eq. 14): −log p(teacher action) − log p(ā^π) over the global action space (student forcing:
  the agent follows its own choice); L_og: −log p(target object) when stopping where it is visible.
- L_zp (eq. 12) on the eq. 11 partition labels and L_zs (eq. 13) on the zone holding the teacher's
  node: first phase only (``aux_fraction`` of the budget), as the paper's curriculum.
- L_ssm: binary cross-entropy of the switch score against "the teacher's node is outside the current
  zone" (the paper trains SSM with the high-level policy without stating a label; this is ours).
- Hierarchical TD actor-critic (eqs. 1-4): low level per step with the environment's AZHP reward;
  high level per sub-goal with r^H = Σ r^L over its interval; y = r + γ v(next) (0 after the last
  step), δ = v − y; actor δ·log π (δ detached), critic ½δ² (eq. 4 writes ln v; a squared TD error
  is the estimator that gradient actually follows for a linear critic). One AdamW steps all parameters;
  γ is the configured discount at both levels; zones and masks are per episode and recomputed each step.

Checkpoints (``checkpoint.pt``, atomically replaced) hold the model, the optimizer, the RNG states, the
iteration, the elapsed training time and the position in the episode order, so ``train`` resumes.
``log.csv`` has one row per update; ``config.json`` the configuration.
"""

from __future__ import annotations

import csv
import json
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from kgnav.envs import GraphNavEnv, make
from kgnav.envs.wrappers import TeacherSignals
from kgnav.errors import ConfigError
from kgnav.metrics import episode_metrics
from kgnav.nn.azhp import AZHPConfig, AZHPModel
from kgnav.nn.checkpoint import load_model, save_checkpoint
from kgnav.planners.azhp import AZHPAgent, Learn


@dataclass(frozen=True)
class TrainSpec:
    """Where and how long to train.

    Attributes:
        env: ``"reverie"`` or ``"house"``.
        env_kwargs: Arguments of the environment (``split="train"`` for REVERIE).
        minutes: Training-time budget (wall clock of updates); resuming adds to the saved time.
        iterations: Or an iteration budget (whichever ends first).
        seed: Seed of the model, the episode order and the sampled actions.
        checkpoint_every: Updates between checkpoints.
    """

    env: str = "house"
    env_kwargs: dict[str, Any] | None = None
    minutes: float = 15.0
    iterations: int | None = None
    seed: int = 0
    checkpoint_every: int = 25


def episode_losses(
    agent: AZHPAgent, env: TeacherSignals, index: int, seed: int, learn: Learn
) -> tuple[torch.Tensor, dict[str, float]]:
    """Run one training episode on ``env`` (which adds the teacher's signals); returns its loss and logged parts."""
    cfg = agent.cfg
    obs, info = env.reset(seed=seed, options={"episode": index})
    agent.reset(info["task"], obs)
    rewards: list[float] = []
    done = False
    while not done:
        action = agent.act(obs, info, learn)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        done = terminated or truncated
    parts: dict[str, torch.Tensor] = {}
    weights = {"zp": cfg.lambda_zp, "zs": cfg.lambda_zs, "nav": cfg.lambda_nav, "og": 1.0, "ssm": 1.0}
    for name, terms in learn.losses.items():
        parts[name] = weights[name] * torch.stack(terms).mean()
    if learn.sample:
        parts.update(td_losses(learn.steps, rewards, cfg.gamma, cfg.rl_weight))
    total = torch.stack(list(parts.values())).sum() if parts else torch.zeros((), requires_grad=True)
    log = {k: float(v.detach()) for k, v in parts.items()} | {"sr": episode_metrics(info["episode"])["sr"]}
    return total, log


def td_losses(
    steps: list[dict[str, Any]], rewards: list[float], gamma: float, weight: float
) -> dict[str, torch.Tensor]:
    """TD actor-critic losses of both levels (AZHP eqs. 1-4); see the module docstring."""
    out: dict[str, torch.Tensor] = {}
    values = [s["value"] for s in steps]
    actor, critic = [], []
    for t, s in enumerate(steps):
        nxt = values[t + 1].detach() if t + 1 < len(values) else torch.zeros(())
        delta = values[t] - (rewards[t] + gamma * nxt)  # eq. 2
        critic.append(0.5 * delta.pow(2))
        if s.get("logp") is not None:
            actor.append(delta.detach() * s["logp"])  # eq. 3
    decisions = [t for t, s in enumerate(steps) if "value_high" in s]
    high_actor, high_critic = [], []
    for k, t in enumerate(decisions):
        end = decisions[k + 1] if k + 1 < len(decisions) else len(steps)
        r_high = sum(rewards[t:end])  # r^H: the sub-goal's low-level rewards
        nxt = steps[end]["value_high"].detach() if end < len(steps) else torch.zeros(())
        delta = steps[t]["value_high"] - (r_high + gamma * nxt)  # eqs. 1-2 at the high level
        high_critic.append(0.5 * delta.pow(2))
        if steps[t].get("logp_high") is not None:
            high_actor.append(delta.detach() * steps[t]["logp_high"])
    for name, terms in (("actor", actor), ("critic", critic), ("actor_high", high_actor), ("critic_high", high_critic)):
        if terms:
            out[name] = weight * torch.stack(terms).mean()
    return out


def _mean(values: list[float]) -> float:
    finite = [v for v in values if not np.isnan(v)]
    return float(np.mean(finite)) if finite else float("nan")


def train(config: AZHPConfig, spec: TrainSpec, out: str | Path, quiet: bool = False) -> dict[str, Any]:
    """Train (or resume) AZHP into folder ``out``; returns a summary of the run.

    Args:
        config: Model and loss configuration.
        spec: Environment, budget, seed.
        out: Run folder (``checkpoint.pt``, ``log.csv``, ``config.json``).
        quiet: No progress bar.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    env_kwargs = dict(spec.env_kwargs or {})
    env_kwargs.setdefault("max_steps", config.max_steps)
    base = make(spec.env, **env_kwargs)
    if not isinstance(base, GraphNavEnv):
        raise ConfigError("env", spec.env, fix="AZHP trains on a graph navigation env (reverie, r2r, house)")
    env = TeacherSignals(base)
    ckpt = folder / "checkpoint.pt"
    torch.manual_seed(spec.seed)
    model = AZHPModel(config)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    rng = np.random.default_rng(spec.seed)
    order = rng.permutation(base.num_episodes).astype(np.int64)
    state: dict[str, Any] = {"iteration": 0, "elapsed": 0.0, "cursor": 0}
    if ckpt.is_file():
        saved = torch.load(ckpt, map_location="cpu", weights_only=False)
        if saved["config"] != config.to_dict():
            raise ConfigError(
                "config", "differs from the checkpoint's", fix=f"use a new --out or the saved config in {folder}"
            )
        model.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        torch.set_rng_state(saved["torch_rng"])
        random.setstate(saved["py_rng"])
        state = saved["state"]
    (folder / "config.json").write_text(
        json.dumps({"config": config.to_dict(), "spec": spec.__dict__}, indent=2, default=str)
    )
    budget = spec.minutes * 60.0
    log_path = folder / "log.csv"
    new_log = not log_path.is_file() or state["iteration"] == 0
    agent = AZHPAgent(model, base.vocabulary)
    start_elapsed = state["elapsed"]
    bar = tqdm(disable=quiet, desc=f"azhp {config.variant}", unit="it", initial=state["iteration"])
    with log_path.open("w" if new_log else "a", newline="") as fh:
        writer = csv.writer(fh)
        if new_log:
            writer.writerow(["iteration", "phase", "elapsed_s", "loss", "nav", "og", "zp", "zs", "ssm", "actor",
                             "critic", "actor_high", "critic_high", "train_sr"])  # fmt: skip
        t0 = time.perf_counter()
        while True:
            elapsed = start_elapsed + time.perf_counter() - t0
            if elapsed >= budget or (spec.iterations is not None and state["iteration"] >= spec.iterations):
                break
            progress = elapsed / budget if spec.iterations is None else state["iteration"] / max(spec.iterations, 1)
            aux = progress < config.aux_fraction
            losses, logs = [], []
            for _ in range(config.batch):
                index = int(order[state["cursor"] % len(order)])
                seed = spec.seed * 1_000_003 + state["cursor"]
                state["cursor"] += 1
                learn = Learn(aux=aux, sample=not aux, teacher_forcing=config.teacher_forcing if aux else 0.0)
                loss, log = episode_losses(agent, env, index, seed, learn)
                losses.append(loss)
                logs.append(log)
            total = torch.stack(losses).mean()
            opt.zero_grad()
            total.backward()  # type: ignore[no-untyped-call]
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            state["iteration"] += 1
            state["elapsed"] = start_elapsed + time.perf_counter() - t0
            row = {k: _mean([lg.get(k, np.nan) for lg in logs]) for k in
                   ("nav", "og", "zp", "zs", "ssm", "actor", "critic", "actor_high", "critic_high", "sr")}  # fmt: skip
            writer.writerow([state["iteration"], "aux+il" if aux else "rl+il", f"{state['elapsed']:.1f}",
                             f"{float(total.detach()):.4f}", *[f"{row[k]:.4f}" for k in row]])  # fmt: skip
            bar.update(1)
            bar.set_postfix(loss=f"{float(total.detach()):.2f}", sr=f"{row['sr']:.2f}")
            if state["iteration"] % spec.checkpoint_every == 0:
                fh.flush()
                _checkpoint(ckpt, model, opt, config, state)
    bar.close()
    _checkpoint(ckpt, model, opt, config, state)
    return {"iterations": state["iteration"], "elapsed_s": state["elapsed"], "episodes": state["cursor"],
            "checkpoint": str(ckpt)}  # fmt: skip


def _checkpoint(
    path: Path, model: AZHPModel, opt: torch.optim.Optimizer, config: AZHPConfig, state: dict[str, Any]
) -> None:
    save_checkpoint(path, {"model": model.state_dict(), "optimizer": opt.state_dict(), "config": config.to_dict(),
                 "state": dict(state), "torch_rng": torch.get_rng_state(), "py_rng": random.getstate()})  # fmt: skip


__all__ = ["TrainSpec", "episode_losses", "load_model", "td_losses", "train"]
