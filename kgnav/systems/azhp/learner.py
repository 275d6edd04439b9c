"""Training AZHP on the shared loop: batched rollouts, imitation + auxiliary zone losses, hierarchical TD.

Each update runs ``batch`` episodes in lock-step on a :class:`~kgnav.envs.vector.NavVectorEnv` (one
batched forward per step for every running episode; :func:`kgnav.envs.rollout.run_episodes`) and turns the
:class:`~kgnav.systems.azhp.agent.AZHPStep` records into losses (AZHP eq. 15, plus RL in the second phase):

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
  chosen is the teacher's, and the agent re-partitions when the teacher's next node leaves the zone: it lies
  in another zone of the last partition (the authors' rule), or of the fresh one than the agent's node (ours:
  the authors' rule alone never fires after a one-zone first partition; see ``ZoneControl._zones``).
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
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import Tensor

from kgnav.envs.rollout import EpisodeTrace, run_episodes
from kgnav.envs.vector import NavVectorEnv
from kgnav.errors import ConfigError
from kgnav.metrics import episode_metrics
from kgnav.systems.azhp.agent import AZHPAgent, AZHPStep, Mode
from kgnav.systems.azhp.model import AZHPConfig, AZHPModel
from kgnav.systems.common import Run
from kgnav.train.parallel import train_parallel
from kgnav.train.spec import LoopSpec, Update, rank_device

if TYPE_CHECKING:
    from .config import Config
from .losses import (
    auxiliary_losses,
    batch_td_losses,
    imitation_losses,
    label_rates,
)

__all__ = ["AZHPLearner", "TrainSpec", "train", "train_azhp"]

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
    "zs_acc",
    "zs_chance",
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
        pause_at: Stop this call after that many updates (see :class:`kgnav.train.spec.LoopSpec`).
        lockstep: Episodes stepped in lock-step (``None``: all ``batch`` of an update at once); 1 runs them one
            after another with batch-of-one forwards (the sequential loop, for comparison or little memory).
        processes: Data-parallel processes (:func:`kgnav.train.parallel.train_parallel`): each steps its share
            of every update's ``batch`` episodes (``batch / processes``, 64 / 2 = 32), the gradients are
            averaged; ``threads`` is then per process.
        extend: Resume with a larger budget than the run's (see :class:`kgnav.train.spec.LoopSpec`).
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


def train_azhp(
    config: AZHPConfig, spec: TrainSpec, out: str | Path, quiet: bool = False, ray: str | None = None
) -> dict[str, Any]:
    """Train (or resume) AZHP into folder ``out`` on the shared loop; returns a summary of the run.

    Args:
        config: Model and loss configuration (``config.batch`` episodes per update).
        spec: Environment, budgets (pre-training + fine-tuning iterations), seed, device.
        out: Run folder (:mod:`kgnav.nn.checkpoint`).
        quiet: No progress bar.
        ray: Place the learners of rank 1 and up on Ray (``"local"`` or a cluster's address; ``None``: this
            machine's processes); see :func:`kgnav.train.parallel.train_parallel`.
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
        partial(AZHPLearner, config, spec),
        loop,
        out,
        quiet=quiet,
        desc=f"azhp {config.variant}",
        system="azhp",
        ray=ray,
    )


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) AZHP into ``out``, then score ``config.eval``'s splits.

    Raises:
        ConfigError: If an evaluation split does not exist (checked before training), or the run is another
            system's.
    """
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
    run = Run(Path(out), train_azhp(config.model, spec, out, quiet=config.quiet, ray=config.ray))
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
