"""Training AZHP on the shared loop: batched rollouts, imitation + auxiliary zone losses, hierarchical TD.

Each update runs ``batch`` episodes in lock-step on a :class:`~kgnav.envs.vector.NavVectorEnv` (one
batched forward per step for every running episode; :func:`kgnav.envs.rollout.run_episodes`) and turns the
:class:`~kgnav.planners.azhp.AZHPStep` records into losses (AZHP eq. 15, plus RL in the second phase):

    L = λ1 L_zp + λ2 L_zs + λ3 L_nav + L_og + L_ssm  [+ w_RL (L_actor^L + L_critic^L + L_actor^H + L_critic^H)]

- L_nav (eq. 14): −log p(teacher action) − log p(ā^π) over the global action space (student forcing, with
  the first phase's teacher-forcing probability); L_og: −log p(target object) when stopping where it is
  visible. Every term is a mean over the batch's decisions.
- L_zp (eq. 12) on the eq. 11 partition labels and L_zs (eq. 13) on the zone holding the teacher's node, at
  every step on a fresh partition of G_t (the equations sum over t), in pre-training and both phases of
  fine-tuning.
- L_ssm: binary cross-entropy of the switch score against the authors' code's label: keep (0) when the zone
  selected on the fresh partition holds the teacher's node, switch (1) otherwise.
- High-level teacher forcing while imitating (the authors' ``if is_train: now_zone = zone_label``): the zone
  chosen is the teacher's, and the agent re-partitions when the teacher's node already lies in another zone.
- Hierarchical TD actor-critic (eqs. 1-4), per episode: low level per step with the environment's AZHP
  reward; high level per sub-goal with r^H = Σ r^L over its interval; y = r + γ v(next) (0 after the last
  step), δ = v − y; actor δ·log π (δ detached), critic ½δ² (eq. 4 writes ln v; a squared TD error is the
  estimator that gradient actually follows for a linear critic). γ is the configured discount at both levels.

Optional pre-training on single-step samples cut from teacher trajectories (AZHP Sec. 4.2's recipe,
batches of 64): ``pretrain_iterations`` updates first, each drawing 64 (episode, step) samples; the agent
reads the teacher's prefix of each episode without deciding, then decides once at the sampled step (a
fresh partition there), all 64 in one batched forward.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor
from torch.nn.utils.rnn import pad_sequence

from kgnav.envs.rollout import EpisodeTrace, run_episodes
from kgnav.envs.vector import NavVectorEnv
from kgnav.errors import ConfigError
from kgnav.metrics import episode_metrics
from kgnav.nn.azhp import AZHPConfig, AZHPModel, load_model
from kgnav.planners.azhp import IGNORE, AZHPAgent, AZHPStep, Mode

from .loop import LoopSpec, Update, rank_device, train_parallel

PRETRAIN_BATCH = 64
"""AZHP Sec. 4.2: pre-training batches of 64 single-step samples."""
COLUMNS = (
    "nav",
    "og",
    "zp",
    "zs",
    "ssm",
    "actor",
    "critic",
    "actor_high",
    "critic_high",
    "train_sr",
    "zp_rate",
    "zs_rate",
    "ssm_rate",
    "ssm_switch_label",
    "high_rate",
)


@dataclass(frozen=True)
class TrainSpec:
    """Where and how long to train.

    Attributes:
        env: ``"reverie"``, ``"r2r"`` or ``"house"``.
        env_kwargs: Arguments of the environment (``split="train"`` for REVERIE).
        iterations: The budget in updates (fine-tuning; the same for every variant).
        minutes: A wall-clock cap (``None``: none).
        seed: Seed of the model, the episode order and the sampled actions.
        checkpoint_every: Updates between checkpoints.
        pretrain_iterations: Updates of single-step pre-training before fine-tuning (0: none).
        device: ``"cpu"`` or ``"cuda"``.
        threads: torch threads on CPU (``None``: torch's default).
        pause_at: Stop this call after that many updates (see :class:`kgnav.train.loop.LoopSpec`).
        lockstep: Episodes stepped in lock-step (``None``: all ``batch`` of an update at once); 1 runs them one
            after another with batch-of-one forwards (the sequential loop, for comparison or little memory).
        processes: Data-parallel processes (:func:`kgnav.train.loop.train_parallel`): each steps its share
            of every update's ``batch`` episodes (``batch / processes``, 64 / 2 = 32), the gradients are
            averaged; ``threads`` is then per process.
        extend: Resume with a larger budget than the run's (see :class:`kgnav.train.loop.LoopSpec`).
    """

    env: str = "house"
    env_kwargs: dict[str, Any] | None = None
    iterations: int = 200
    minutes: float | None = None
    seed: int = 0
    checkpoint_every: int = 25
    pretrain_iterations: int = 0
    device: str = "cpu"
    threads: int | None = 1
    pause_at: int | None = None
    lockstep: int | None = None
    processes: int = 1
    extend: bool = False
    snapshot_every: int | None = None


def imitation_losses(steps: list[AZHPStep]) -> dict[str, Tensor]:
    """L_nav (eq. 14: the teacher's action and ā^π) and L_og over a batch's decisions (means)."""
    out: dict[str, Tensor] = {}
    full = [s.full for s in steps if s.full.numel()]
    if full:
        width = max(f.shape[1] for f in full)
        logits = torch.cat([_pad(s.full, width) for s in steps if s.full.numel()])
        teacher = torch.cat([_remap(s.teacher, s.full.shape[1], width) for s in steps if s.full.numel()])
        heuristic = torch.cat([_remap(s.heuristic, s.full.shape[1], width) for s in steps if s.full.numel()])
        terms = [F.cross_entropy(logits, t, ignore_index=IGNORE) for t in (teacher, heuristic) if (t != IGNORE).any()]
        if terms:  # the mean of both labels' terms, as a sum over the batch's terms of either kind
            out["nav"] = torch.stack(terms).mean()
    og = [row for s in steps for row in s.og]
    if og:
        out["og"] = _row_cross_entropy(og)
    return out


def auxiliary_losses(steps: list[AZHPStep]) -> dict[str, Tensor]:
    """L_zp (eq. 12), L_zs (eq. 13) and L_ssm over a batch's decisions (means)."""
    out: dict[str, Tensor] = {}
    zp = [-logp.mean() for s in steps for logp in s.zp_logp]
    if zp:
        out["zp"] = torch.stack(zp).mean()
    zs = [row for s in steps for row in s.zs]
    if zs:
        out["zs"] = _row_cross_entropy(zs)
    ssm = [(logit, label) for s in steps for logit, label in s.ssm]
    if ssm:
        logits = torch.stack([logit for logit, _ in ssm])
        labels = torch.tensor([label for _, label in ssm], device=logits.device)
        out["ssm"] = F.binary_cross_entropy_with_logits(logits, labels)
    return out


def _row_cross_entropy(rows: list[tuple[Tensor, int]]) -> Tensor:
    """The mean cross-entropy of score vectors of different lengths, each with its label.

    The rows are padded with −inf (probability 0, gradient 0) and scored in one call: the mean of the rows'
    own cross-entropies, in one pair of kernels instead of a pair per row.
    """
    scores = pad_sequence([row for row, _ in rows], batch_first=True, padding_value=float("-inf"))
    return F.cross_entropy(scores, torch.tensor([label for _, label in rows], device=scores.device))


def label_rates(steps: list[AZHPStep]) -> dict[str, float]:
    """How often each auxiliary label occurs, per decision.

    L_zp and L_zs rows (fresh partitions with two or more zones), SSM labels and the share of them that
    say "switch", and high-level decisions.
    """
    decisions = sum(len(s.slots) for s in steps)
    if not decisions:
        return {}
    ssm = [label for s in steps for _, label in s.ssm]
    return {
        "zp_rate": sum(len(s.zp_logp) for s in steps) / decisions,
        "zs_rate": sum(len(s.zs) for s in steps) / decisions,
        "ssm_rate": len(ssm) / decisions,
        "ssm_switch_label": float(np.mean(ssm)) if ssm else float("nan"),
        "high_rate": sum(len(s.high) for s in steps) / decisions,
    }


def td_losses(
    steps: list[dict[str, Any]], rewards: list[float], gamma: float, weight: float
) -> dict[str, torch.Tensor]:
    """TD actor-critic losses of both levels for one episode (AZHP eqs. 1-4); see the module docstring.

    Args:
        steps: Per step ``{"value", "logp"?, "value_high"?, "logp_high"?}`` (tensors).
        rewards: The low-level reward after each step.
        gamma: Discount at both levels.
        weight: w_RL.
    """
    values = [s["value"] for s in steps]
    actor, critic = [], []
    for t, s in enumerate(steps):
        nxt = values[t + 1].detach() if t + 1 < len(values) else torch.zeros(())
        delta = values[t] - (rewards[t] + gamma * nxt)  # eq. 2
        critic.append(0.5 * delta.pow(2))
        if s.get("logp") is not None:
            actor.append(delta.detach() * s["logp"])  # eq. 3
    high_actor, high_critic = _high_level(steps, rewards, gamma)
    out: dict[str, torch.Tensor] = {}
    for name, terms in (("actor", actor), ("critic", critic), ("actor_high", high_actor), ("critic_high", high_critic)):
        if terms:
            out[name] = weight * torch.stack(terms).mean()
    return out


def _high_level(steps: list[dict[str, Any]], rewards: list[float], gamma: float) -> tuple[list[Tensor], list[Tensor]]:
    """The high level's actor and critic terms (eqs. 1-2 over sub-goals: r^H sums a sub-goal's rewards)."""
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
    return high_actor, high_critic


def batch_td_losses(traces: list[EpisodeTrace], gamma: float, weight: float) -> list[dict[str, Tensor]]:
    """:func:`td_losses` of every episode of a batch, equal bit for bit, values and gradients (tested).

    The low level reads every episode's values and log-probabilities with one index into the batch's
    decisions (instead of one select per step, each a full-size zero tensor in the backward) and forms eq. 2-3
    as vector operations over the episode's steps; the high level, a few sub-goals per episode, as
    :func:`td_losses` does.
    """
    steps = list({id(s): s for t in traces for s, _ in t.decisions}.values())
    at = {id(s): k for k, s in enumerate(steps)}
    v_off = np.cumsum([0] + [len(s.slots) for s in steps])
    logp = [s.log_probs() for s in steps]
    l_off = np.cumsum([0] + [lp.numel() for lp in logp])
    values = torch.cat([s.value for s in steps])
    log_probs = torch.cat([lp.reshape(-1) for lp in logp])
    out: list[dict[str, Tensor]] = []
    for trace in traces:
        v_at, l_at, acted = [], [], []
        for t, (step, row) in enumerate(trace.decisions):
            k = at[id(step)]
            v_at.append(int(v_off[k]) + row)
            c = int(step.choice[row])
            if c != IGNORE:
                l_at.append(int(l_off[k]) + row * logp[k].shape[1] + c)
                acted.append(t)
        v = values[torch.tensor(v_at, device=values.device)]
        nxt = torch.cat([v[1:].detach(), v.new_zeros(1)])
        rewards = torch.tensor(trace.rewards, dtype=v.dtype, device=v.device)
        delta = v - (rewards + gamma * nxt)  # eq. 2
        terms: dict[str, Tensor] = {"critic": weight * (0.5 * delta.pow(2)).mean()}
        if acted:
            chosen = log_probs[torch.tensor(l_at, device=values.device)]
            terms["actor"] = weight * (delta.detach()[torch.tensor(acted, device=v.device)] * chosen).mean()  # eq. 3
        high_actor, high_critic = _high_level(episode_steps(trace, low=False), trace.rewards, gamma)
        for name, high in (("actor_high", high_actor), ("critic_high", high_critic)):
            if high:
                terms[name] = weight * torch.stack(high).mean()
        out.append({k: terms[k] for k in ("actor", "critic", "actor_high", "critic_high") if k in terms})
    return out


def episode_steps(trace: EpisodeTrace, low: bool = True) -> list[dict[str, Any]]:
    """One episode's per-step TD quantities, read from the batched records of its decisions.

    ``low=False``: the high level's alone (no ``value`` or ``logp``).
    """
    out = []
    for step, row in trace.decisions:
        item: dict[str, Any] = {}
        if low:
            item["value"] = step.value[row]
            c = int(step.choice[row])
            if c != IGNORE:
                item["logp"] = step.log_probs()[row, c]
        if row in step.high:
            k = step.high.index(row)
            item["value_high"] = step.value_high[k]
            if k < len(step.logp_high):
                item["logp_high"] = step.logp_high[k]
        out.append(item)
    return out


def _pad(logits: Tensor, width: int) -> Tensor:
    """(b, n + 1) logits to (b, width): the stop column moves last, the new node columns are −inf."""
    n = logits.shape[1] - 1
    if n + 1 == width:
        return logits
    pad = logits.new_full((logits.shape[0], width - n - 1), float("-inf"))
    return torch.cat([logits[:, :n], pad, logits[:, n:]], dim=1)


def _remap(labels: Tensor, n_plus_1: int, width: int) -> Tensor:
    """Labels of (b, n + 1) logits in the padded width: stop (``n``) becomes ``width - 1``."""
    return torch.where(labels == n_plus_1 - 1, torch.full_like(labels, width - 1), labels)


class AZHPLearner:
    """AZHP on the shared loop (a :class:`kgnav.train.loop.Learner`).

    Args:
        config: Model and loss configuration.
        spec: Environment, budgets, seed, device.
    """

    columns: tuple[str, ...] = COLUMNS

    def __init__(self, config: AZHPConfig, spec: TrainSpec, rank: int = 0, world: int = 1) -> None:
        self.cfg, self.spec, self.cursor = config, spec, 0
        self.rank, self.world = rank, world  # this process's share of each batch (train_parallel)
        if self.spec.env not in ("reverie", "r2r", "house"):
            raise ConfigError("env", self.spec.env, fix="AZHP trains on a graph navigation env (reverie, r2r, house)")
        if not 0 <= rank < world or world > config.batch:
            raise ConfigError("processes", world, fix=f"at most batch = {config.batch} processes, rank below them")
        torch.manual_seed(self.spec.seed)
        self.model: torch.nn.Module = AZHPModel(config)
        if rank:  # the same initial weights in every process, its own draws (sampled actions, teacher forcing)
            torch.manual_seed(self.spec.seed * 1_000_003 + rank)
        env_kwargs = dict(self.spec.env_kwargs or {})
        env_kwargs.setdefault("max_steps", config.max_steps)
        if spec.lockstep is not None and spec.lockstep < 1:
            raise ConfigError("lockstep", spec.lockstep, fix="step 1 or more episodes at once")
        share = -(-config.batch // world)
        self.lockstep = min(spec.lockstep or share, share)
        width = max(self.lockstep, -(-PRETRAIN_BATCH // world) if self.spec.pretrain_iterations else 1)
        self.venv = NavVectorEnv.make(self.spec.env, width, env_kwargs=env_kwargs, wrappers=("teacher",))
        base: Any = self.venv.envs[0].unwrapped
        self.order = np.random.default_rng(self.spec.seed).permutation(base.num_episodes).astype(np.int64)
        self.agent = AZHPAgent(self.model, base.vocabulary, rank_device(self.spec.device, rank, world))
        self.rng = np.random.default_rng([self.spec.seed, 1] if world == 1 else [self.spec.seed, 1, rank])
        self._lengths: dict[int, int] = {}  # teacher episode lengths (single-step sampling)

    # ------------------------------------------------------------------ the Learner protocol
    def phase(self, iteration: int, budget: int) -> str:
        """``pretrain`` for the first ``pretrain_iterations``, then ``aux+il`` and ``rl+il`` (curriculum)."""
        pre = min(self.spec.pretrain_iterations, budget)
        if iteration < pre:
            return "pretrain"
        fine = max(budget - pre, 1)
        return "aux+il" if (iteration - pre) / fine < self.cfg.aux_fraction else "rl+il"

    def config(self) -> dict[str, Any]:
        """The run's configuration (what a resumed run must repeat; the budgets may grow)."""
        free = (
            "iterations",
            "minutes",
            "checkpoint_every",
            "pause_at",
            "processes",
            "extend",
            "snapshot_every",
        )  # the loop has them
        spec = {k: v for k, v in asdict(self.spec).items() if k not in free}
        return {"model": self.cfg.to_dict(), "spec": spec}

    def state_dict(self) -> dict[str, Any]:
        """The episode cursor and the sampling generator."""
        return {"cursor": self.cursor, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.cursor = int(state["cursor"])
        self.rng.bit_generator.state = state["rng"]

    def _next(self, count: int) -> list[tuple[int, int]]:
        """The next ``count`` ``(episode, seed)`` of the schedule; this process's share of them."""
        out = []
        for _ in range(count):
            out.append((int(self.order[self.cursor % len(self.order)]), self.spec.seed * 1_000_003 + self.cursor))
            self.cursor += 1
        return out[self.rank :: self.world]

    def update(self, iteration: int, phase: str) -> Update:
        """One batch: single-step samples (``pretrain``) or whole episodes, and their losses."""
        if phase == "pretrain":
            return self._pretrain()
        imitate = phase == "aux+il"
        mode: Mode = "argmax" if imitate else "sample"
        tf = self.cfg.teacher_forcing if imitate else 0.0
        episodes = self._next(self.cfg.batch)
        agent = self.agent

        def start(slot: int, obs: Any, info: dict[str, Any]) -> None:
            agent.reset(info["task"], obs, slot)

        def decide(slots: list[int], obs: list[Any], infos: list[dict[str, Any]]) -> tuple[list[int], AZHPStep]:
            return agent.act(obs, infos, slots, mode=mode, teacher_forcing=tf, learn=True, aux=True)

        traces: list[EpisodeTrace] = []
        env_steps = 0
        for k in range(0, len(episodes), self.lockstep):
            chunk, taken = run_episodes(self.venv, episodes[k : k + self.lockstep], start, decide)
            traces += chunk
            env_steps += taken
        agent.release()  # the instructions' graph belongs to this update's losses alone
        steps = list({id(s): s for t in traces for s, _ in t.decisions}.values())
        parts = self._weighted(imitation_losses(steps) | auxiliary_losses(steps))
        rates = label_rates(steps)
        if not imitate:
            rl: dict[str, list[Tensor]] = {}
            for terms in batch_td_losses(traces, self.cfg.gamma, self.cfg.rl_weight):
                for name, value in terms.items():
                    rl.setdefault(name, []).append(value)
            parts |= {name: torch.stack(v).mean() for name, v in rl.items()}
        sr = float(np.mean([episode_metrics(t.final["episode"])["sr"] for t in traces]))
        return self._update(parts, env_steps, len(traces), sr, rates)

    def _weighted(self, parts: dict[str, Tensor]) -> dict[str, Tensor]:
        c = self.cfg
        weights = {"zp": c.lambda_zp, "zs": c.lambda_zs, "nav": c.lambda_nav, "og": 1.0, "ssm": 1.0}
        return {k: weights[k] * v for k, v in parts.items()}

    def _update(
        self, parts: dict[str, Tensor], env_steps: int, episodes: int, sr: float, rates: dict[str, float]
    ) -> Update:
        loss = torch.stack(list(parts.values())).sum() if parts else None
        logs = {k: float(v.detach()) for k, v in parts.items()} | {"train_sr": sr} | rates
        return Update(loss, logs, env_steps, episodes)

    # ------------------------------------------------------------------ single-step samples
    def _teacher_length(self, episode: int, seed: int) -> int:
        """Decisions the teacher takes in an episode (found once, by running it)."""
        if episode not in self._lengths:
            env = self.venv.envs[0]
            _, info = env.reset(seed=seed, options={"episode": episode})
            steps, done = 0, False
            while not done:
                _, _, term, trunc, info = env.step(info["teacher"].action)
                steps, done = steps + 1, term or trunc
            self._lengths[episode] = steps
        return self._lengths[episode]

    def _pretrain(self) -> Update:
        """64 single steps cut from teacher trajectories, decided in one batched forward."""
        episodes = self._next(PRETRAIN_BATCH)
        cuts = [int(self.rng.integers(self._teacher_length(e, s))) for e, s in episodes]
        obs, infos = self.venv.begin(episodes)
        obs, infos = list(obs), list(infos)
        env_steps = sum(self._lengths[e] for e, _ in episodes)  # the length runs
        for slot in range(len(episodes)):
            self.agent.reset(infos[slot]["task"], obs[slot], slot)
            for _ in range(cuts[slot]):  # the teacher's prefix, read without deciding
                self.agent.observe(obs[slot], infos[slot], slot)
                ((obs[slot], _, _, _, infos[slot]),) = self.venv.advance([slot], [infos[slot]["teacher"].action])
                env_steps += 1
        _, step = self.agent.act(obs, infos, list(range(len(episodes))), mode="teacher", learn=True, aux=True)
        self.agent.release()
        parts = self._weighted(imitation_losses([step]) | auxiliary_losses([step]))
        return self._update(parts, env_steps, len(episodes), float("nan"), label_rates([step]))


def train(config: AZHPConfig, spec: TrainSpec, out: str | Path, quiet: bool = False) -> dict[str, Any]:
    """Train (or resume) AZHP into folder ``out`` on the shared loop; returns a summary of the run.

    Args:
        config: Model and loss configuration (``config.batch`` episodes per update).
        spec: Environment, budgets (pre-training + fine-tuning iterations), seed, device.
        out: Run folder (:mod:`kgnav.nn.checkpoint`).
        quiet: No progress bar.
    """
    loop = LoopSpec(
        iterations=spec.pretrain_iterations + spec.iterations,
        minutes=spec.minutes,
        extend=spec.extend,
        snapshot_every=spec.snapshot_every,
        seed=spec.seed,
        checkpoint_every=spec.checkpoint_every,
        device=spec.device,
        threads=spec.threads,
        clip=5.0,
        lr=config.lr,
        weight_decay=config.weight_decay,
        pause_at=spec.pause_at,
        processes=spec.processes,
    )
    return train_parallel(
        partial(AZHPLearner, config, spec), loop, out, quiet=quiet, desc=f"azhp {config.variant}", system="azhp"
    )


__all__ = [
    "AZHPLearner",
    "TrainSpec",
    "auxiliary_losses",
    "batch_td_losses",
    "imitation_losses",
    "label_rates",
    "load_model",
    "td_losses",
    "train",
]
