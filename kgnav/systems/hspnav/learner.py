"""Double DQN for HSPNav's sub-goal policy (HSPNav eq. 1) on the shared loop.

Each update steps ``envs`` objectnav episodes (the ``"subgoal"`` layout, an M × M local map) once with an
ε-greedy policy over the Q-map, pushes the transitions into a replay buffer, and — once ``warmup``
transitions are in — takes one gradient step on a sampled batch:

    y = r + γ (1 − done) Q_target(s', argmax_a Q(s', a)),   loss = Huber(Q(s, a), y)   (eq. 1, Double DQN)

with γ = 0.99 (Sec. IV-A), the target network copied every ``target_every`` updates, Adam 1e-4 and the
gradient clipped to norm 1 (the authors' ``HPNav_agent.py``). ε decays linearly from ``eps_start`` to
``eps_end`` over ``eps_fraction`` of the budget. The reward is the env's, HSPNav's eq. 2.

With ``teacher = N`` the first N updates regress the whole Q-map on a privileged teacher's values instead
(:func:`~kgnav.envs.objectnav_teacher.subgoal_values`, from the ``teacher`` wrapper's ``info["teacher"]``):

    loss = Huber(Q̄(s), Q̄_oracle(s)) + mean_a Huber(Q(s, a) − Q̄(s), Q_oracle(s, a) − Q̄_oracle(s))

over the M² − 1 movable pixels a (Q̄: their mean; :func:`teacher_q_loss`, which also has the plain
Huber(Q, Q_oracle)) on replayed states. It acts DAgger-style: the teacher's sub-goal with probability β,
falling linearly from 1 to 0 over the N updates, else the network's own greedy one, so the states come
more and more from the network's own visits. With ``augment`` each regressed state is first turned by
one of the 8 symmetries of the square about the robot (:func:`dihedral`), its values with it.
Double DQN then fine-tunes for the rest of the budget, its ε
schedule starting after the N updates.

This is our reading of the authors' ``train_agent.py``, whose ``--Q_pretrained`` fine-tunes an already
trained Q-network for 3,000 transitions; the paper does not say how that network was trained. One
regression step supervises all 4,095 actions of a state, against one for a TD step. And the oracle's
values carry the action gap a TD target must otherwise find under its own noise: on training states the
best pixel beats the median one by 0.1-0.2 (logged as ``gap``), on values of 10-20.

Stopping is not one of the 4,096 actions the network learns: the agent stops when its stop check fires
(the goal category within 1 m in the current frame, :class:`~kgnav.systems.hspnav.perception.HSPNavPerception`),
as the authors' agent does; the centre pixel (no move) is masked out of the Q-map's choices. The stop is
still a transition of the replay — the centre pixel's, terminal, with eq. 2's full reward (+10 on
success) — and a move into a state where the check fires bootstraps on that state's stop value rather than
its best move (:func:`double_dqn_loss`'s ``stops``), so the success reward reaches the moves that led to it.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from kgnav.contract import TeacherSignal
from kgnav.envs.completion import CompletionCategories
from kgnav.envs.objectnav import ObjectNavEnv
from kgnav.envs.objectnav_tasks import ObjectNavTasks
from kgnav.envs.objectnav_teacher import ORACLE_GAMMA
from kgnav.envs.segmentation import SegmentationNoise
from kgnav.envs.wrappers import TeacherSignals
from kgnav.errors import ConfigError
from kgnav.goals import GOALS
from kgnav.nn.checkpoint import claim_run
from kgnav.systems.common import Run, project
from kgnav.systems.hspnav.losses import dihedral, double_dqn_loss, rank_loss, teacher_q_loss
from kgnav.systems.hspnav.model import HSPNavConfig, HSPNavNet
from kgnav.systems.hspnav.perception import (
    HSPNavPerception,
    HSPNavState,
    batch_states,
    centre_pixel,
    hspnav_knowledge,
    masked_q,
    random_subgoal,
)
from kgnav.train.loop import train_loop
from kgnav.train.spec import LoopSpec, Update, announce

if TYPE_CHECKING:
    from .config import Config

__all__ = ["HSPNavLearner", "HSPNavRun", "double_dqn_loss", "teacher_q_loss", "train", "train_hspnav"]

GAMMA = ORACLE_GAMMA
"""HSPNav Sec. IV-A: the discount factor γ = 0.99 (the teacher's values use the same)."""

Transition = tuple[HSPNavState, int, float, HSPNavState, float, "NDArray[np.float32] | None"]
"""(s, a, r, s', terminated, the teacher's values at s or ``None``) in the replay."""


@dataclass(frozen=True)
class HSPNavRun:
    """A Double DQN run.

    Attributes:
        model: The network (``gsp=False``: "−GSP").
        envs: Episodes stepped per update.
        episodes: Training episodes (objectnav seed ``seed``).
        seed: Seed of the training houses.
        gt_semantics: True labels at confidence 1 ("+GT") instead of the segmentation noise model.
        replay: Replay capacity (transitions).
        batch: Transitions per gradient step.
        warmup: Transitions collected before learning.
        target_every: Updates between target-network copies.
        eps_start, eps_end, eps_fraction: The ε-greedy schedule.
        lr: Adam's learning rate.
        max_steps: Steps per training episode.
        category_houses: Training houses whose object counts pick the 40 categories.
        teacher: Updates at the start that regress the Q-map on the teacher's values (DAgger; see the module
            docstring; 0: Double DQN from scratch, as the paper's eq. 1 alone).
        teacher_target: ``"advantage"``, ``"values"`` or ``"distill"``: :func:`teacher_q_loss`'s form.
        imitation: In the Double DQN updates after the teacher's, the weight λ of the teacher's ranking
            (:func:`~kgnav.systems.hspnav.losses.rank_loss`) on replayed states that carry its values, beside
            the TD loss (DQfD's supervised term, Hester et al. 2018, eq. 6; 0: TD alone).
        augment: In the teacher's updates, turn each regressed state and its values by a random symmetry of
            the square about the robot (:func:`dihedral`; −GSP only).
        subset: Train on these episodes of the set only (``None``: all ``episodes``), e.g. a tiny fixed task.
        completion: A ``kgnav train smcn`` run whose network completes each step's local map before the Q-map
            reads it (HSPNav Sec. III-B's m̂_t; its categories must be this run's); ``None``: the observed map.
        top_k: The segmenter's labels per pixel fused into the map (1: its top label; 3: its top 3 with their
            confidences, as Alg. 1 fuses distributions).
    """

    model: HSPNavConfig = field(default_factory=HSPNavConfig)
    envs: int = 4
    episodes: int = 2000
    seed: int = 0
    gt_semantics: bool = False
    replay: int = 5000
    batch: int = 16
    warmup: int = 200
    target_every: int = 100
    eps_start: float = 1.0
    eps_end: float = 0.1
    eps_fraction: float = 0.5
    lr: float = 1e-4
    max_steps: int = 500
    category_houses: int = 100
    teacher: int = 0
    teacher_target: Literal["advantage", "values", "distill"] = "advantage"
    imitation: float = 0.0
    completion: str | None = None
    top_k: int = 1
    augment: bool = False
    subset: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.subset is not None and (not self.subset or not all(0 <= i < self.episodes for i in self.subset)):
            raise ConfigError("subset", self.subset, fix=f"indices of episodes in [0, {self.episodes}), at least one")
        if self.top_k not in (1, 2, 3):
            raise ConfigError("top_k", self.top_k, fix="1, 2 or 3 labels per pixel (the segmenter gives 3)")
        if self.envs < 1:
            raise ConfigError("envs", self.envs, fix="1 or more episodes stepped per update")
        if self.episodes < 1:
            raise ConfigError("episodes", self.episodes, fix="1 or more training episodes")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError("lr", self.lr, fix="a positive, finite learning rate (e.g. 1e-4)")
        if not 1 <= self.batch <= self.replay:
            raise ConfigError("batch", self.batch, fix=f"1 <= batch <= replay ({self.replay})")
        if self.teacher < 0:
            raise ConfigError("teacher", self.teacher, fix="0 (no teacher) or a number of updates")
        if not (math.isfinite(self.imitation) and self.imitation >= 0):
            raise ConfigError("imitation", self.imitation, fix="a weight >= 0 (0: Double DQN alone after the teacher)")
        if self.imitation and not self.teacher:
            raise ConfigError(
                "imitation", self.imitation, fix="the teacher's ranking needs the teacher: give --teacher N"
            )
        if self.teacher_target not in ("advantage", "values", "distill"):
            raise ConfigError("teacher_target", self.teacher_target, fix="'advantage' or 'values'")
        if self.augment and self.model.gsp:
            raise ConfigError(
                "augment", self.augment, fix="augment the −GSP network only (the GSP's nodes do not turn with it)"
            )
        if self.augment and not self.teacher:
            raise ConfigError("augment", self.augment, fix="augment needs teacher > 0 (it turns the teacher's values)")
        if not 0.0 <= self.eps_end <= self.eps_start <= 1.0:
            raise ConfigError("eps_start", self.eps_start, fix=f"0 <= eps_end ({self.eps_end}) <= eps_start <= 1")


def load_completion(run: str | Path, categories: CompletionCategories, device: str) -> nn.Module:
    """The completion network of a ``kgnav train smcn`` run, checked against HSPNav's categories.

    Raises:
        ConfigError: If the run's 40 categories are not ``categories`` (train SMCN on the same houses:
            ``--category-houses`` and the data seed of both runs agree).
    """
    from kgnav.registry import get

    load = get("system", "smcn").load  # through the registry: systems never import each other
    assert load is not None
    loaded = load(run, device)
    net: nn.Module = loaded[0]
    theirs: CompletionCategories = loaded[1]
    if tuple(theirs.names) != tuple(categories.names):
        differ = sorted(set(theirs.names) ^ set(categories.names))[:4]
        raise ConfigError(
            "completion",
            str(run),
            fix=f"an SMCN run over HSPNav's {len(categories.names)} categories (they differ in {differ} ...): "
            "train it on the same category houses and seed",
        )
    for p in net.parameters():
        p.requires_grad_(False)
    return net


class HSPNavLearner:
    """Double DQN on the shared loop; see the module docstring."""

    columns = ("epsilon", "q", "return", "success", "replay", "beta", "gap", "imitation", "stops_stored")
    """``stops_stored``: the share of the episodes ended by a stop so far whose stop entered the replay as a
    terminal transition (eq. 2's +10 reaches a TD target only so; issue 40's first defect made it 0)."""

    def __init__(self, run: HSPNavRun, device: str, budget: int, seed: int) -> None:
        self.run, self.device, self.budget = run, device, budget
        tasks = ObjectNavTasks(seed=run.seed, episodes=run.episodes, per_house=10)
        self.categories = CompletionCategories.from_houses(tasks, range(run.category_houses), k=run.model.classes)
        channels = tuple(self.categories.names.index(name) for name in GOALS)  # each goal is a category
        self.config_model = c = replace(run.model, goal_categories=run.model.goal_categories or channels)
        noise = None if run.gt_semantics else SegmentationNoise()
        self.envs: list[Any] = [
            ObjectNavEnv(tasks, max_steps=run.max_steps, noise=noise, actions="subgoal", local_map=c.map_size)
            for _ in range(run.envs)
        ]
        if run.teacher:
            self.envs = [TeacherSignals(e) for e in self.envs]
        relations, encoding = hspnav_knowledge()
        vocabulary = self.envs[0].unwrapped.vocabulary.labels
        completion = load_completion(run.completion, self.categories, device) if run.completion else None
        self.perception = [
            HSPNavPerception(
                self.categories,
                vocabulary,
                c.map_size,
                completion=completion,
                top_k=run.top_k,
                relations=relations,
                encoding=encoding,
                camera=e.unwrapped.camera,
                gsp=c.gsp,
            )
            for e in self.envs
        ]
        self.net = HSPNavNet(c)
        self.target = copy.deepcopy(self.net)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=run.lr)
        self.rng = np.random.default_rng([seed, 0x44514E])
        self.buffer: list[Transition] = []
        self.signals: list[TeacherSignal | None] = [None] * run.envs  # the teacher's, for the next step
        self.cursor = 0
        self.states: list[HSPNavState | None] = [None] * run.envs
        self.returns = [0.0] * run.envs
        self.finished: deque[tuple[float, float]] = deque(maxlen=20)  # the last episodes' (return, success)
        self.scaled = False  # whether the Q-map's output bias was set from the first teacher batch
        self.stops = [0, 0]  # episodes ended by a stop, and their stops stored terminal (_push counts them)

    @property
    def model(self) -> nn.Module:
        """The online Q-network."""
        return self.net

    def phase(self, iteration: int, budget: int) -> str:
        """Collecting only, then regressing on the teacher (``teacher`` updates), then Double DQN."""
        if len(self.buffer) < self.run.warmup:
            return "collect"
        return "teacher" if iteration < self.run.teacher else "ddqn"

    def epsilon(self, iteration: int) -> float:
        """The linear ε schedule, over the updates after the teacher's."""
        r = self.run
        span = max(1.0, r.eps_fraction * (self.budget - r.teacher))
        return float(r.eps_end + (r.eps_start - r.eps_end) * max(0.0, 1.0 - (iteration - r.teacher) / span))

    def beta(self, iteration: int) -> float:
        """DAgger's β: the probability of the teacher's action, 1 → 0 over the teacher's updates."""
        return max(0.0, 1.0 - iteration / self.run.teacher) if iteration < self.run.teacher else 0.0

    def _reset(self, k: int) -> HSPNavState:
        env = self.envs[k]
        pool = self.run.subset
        episode = int(self.rng.integers(len(env.unwrapped.tasks))) if pool is None else int(self.rng.choice(pool))
        obs, info = env.reset(seed=int(self.rng.integers(2**31)), options={"episode": episode})
        self.signals[k] = info.get("teacher")
        self.perception[k].reset(tuple(float(v) for v in obs["pose"]), int(obs["goal"]))  # type: ignore[arg-type]
        self.returns[k] = 0.0
        return self.perception[k].observe(obs)

    def update(self, iteration: int, phase: str) -> Update:
        """Step every env once, store the transitions, learn from one replayed batch."""
        r, m = self.run, self.run.model.map_size
        teaching = iteration < r.teacher
        eps, beta = (0.0, self.beta(iteration)) if teaching else (self.epsilon(iteration), 0.0)
        states = [s if s is not None else self._reset(k) for k, s in enumerate(self.states)]
        self.net.eval()
        with torch.no_grad():
            q = masked_q(self.net(**batch_states(states, r.model.classes, self.device)), m)
        self.net.train()
        greedy = q.argmax(1).cpu().numpy()
        steps, ended = 0, 0
        for k, (env, state) in enumerate(zip(self.envs, states, strict=True)):
            signal = self.signals[k]
            values = signal.values if signal is not None else None
            if state.goal_seen:
                action = env.unwrapped.stop_action
            elif teaching and signal is not None and values is not None and self.rng.random() < beta:
                action = signal.action  # the stop check decides stopping: a teacher's stop is its best move
                if action == env.unwrapped.stop_action:
                    action = int(np.where(np.arange(m * m) == centre_pixel(m), -np.inf, values).argmax())
            elif self.rng.random() < eps:
                action = random_subgoal(self.rng, m)
            else:
                action = int(greedy[k])
            obs, reward, term, trunc, info = env.step(action)
            steps += 1
            self.returns[k] += reward
            nxt = self.perception[k].observe(obs)
            done = term or trunc
            # every transition is stored, the stop that ends an episode too: terminal, with its full reward
            kept = values if teaching or r.imitation else None  # the teacher's values ride along for imitation
            self._push((state, action, float(reward), nxt, float(term), kept))
            self.signals[k] = info.get("teacher")
            self.stops[0] += int(term)
            if done:
                ended += 1
                self.finished.append((self.returns[k], float(info["success"])))
                self.states[k] = None
            else:
                self.states[k] = nxt
        logs = {"epsilon": eps, "replay": float(len(self.buffer))}
        if self.stops[0]:
            logs["stops_stored"] = self.stops[1] / self.stops[0]
        if teaching:
            logs["beta"] = beta
        if self.finished:
            logs["return"], logs["success"] = (float(v) for v in np.mean(self.finished, axis=0))
        if iteration % r.target_every == 0:
            self.target.load_state_dict(self.net.state_dict())
        if len(self.buffer) < max(r.warmup, r.batch):
            return Update(None, logs, env_steps=steps, episodes=ended)
        picks = self.rng.choice(len(self.buffer), r.batch, replace=False)
        batch = [self.buffer[i] for i in picks]
        if teaching:
            taught = [b for b in batch if b[5] is not None]
            if not taught:
                return Update(None, logs, env_steps=steps, episodes=ended)
            states_t = [b[0] for b in taught]
            v = np.stack([b[5] for b in taught if b[5] is not None])
            if r.augment:
                ks = self.rng.integers(0, 8, len(taught))
                turned = [dihedral(st.local, val, int(k)) for st, val, k in zip(states_t, v, ks, strict=True)]
                states_t = [replace(st, local=loc) for st, (loc, _) in zip(states_t, turned, strict=True)]
                v = np.stack([val for _, val in turned])
            s = batch_states(states_t, r.model.classes, self.device)
            movable = np.delete(v, centre_pixel(m), axis=1)
            movable = movable[:, ~np.isnan(movable).any(0)]
            if not self.scaled:  # the Q-map's output bias starts at the values' level (module docstring)
                self.net.start_at(float(movable.mean()))
                self.scaled = True
            logs["q"] = float(movable.mean())
            logs["gap"] = float((movable.max(1) - np.median(movable, axis=1)).mean())
            return Update(
                teacher_q_loss(self.net, s, torch.from_numpy(v).to(self.device), m, r.teacher_target),
                logs,
                env_steps=steps,
                episodes=ended,
            )
        s = batch_states([b[0] for b in batch], r.model.classes, self.device)
        s2 = batch_states([b[3] for b in batch], r.model.classes, self.device)
        a = torch.tensor([b[1] for b in batch], device=self.device)
        rew = torch.tensor([b[2] for b in batch], device=self.device, dtype=torch.float32)
        done_t = torch.tensor([b[4] for b in batch], device=self.device, dtype=torch.float32)
        stops = torch.tensor([b[3].goal_seen for b in batch], device=self.device)
        q_all = self.net(**s)
        loss, y = double_dqn_loss(self.net, self.target, s, a, rew, s2, done_t, GAMMA, m, stops, q_all=q_all)
        logs["q"] = float(y.mean())
        taught = [k for k, b in enumerate(batch) if b[5] is not None]
        if r.imitation and taught:
            oracle = torch.from_numpy(np.stack([batch[k][5] for k in taught])).to(self.device)  # type: ignore[misc]
            moves = torch.arange(m * m, device=self.device) != centre_pixel(m)
            imitation = rank_loss(q_all[taught][:, moves], oracle[:, moves])
            logs["imitation"] = float(imitation.detach())
            loss = loss + r.imitation * imitation
        return Update(loss, logs, env_steps=steps, episodes=ended)

    def _push(self, item: Transition) -> None:
        self.stops[1] += int(item[4] > 0)  # a terminal transition: an episode's stop
        if len(self.buffer) < self.run.replay:
            self.buffer.append(item)
        else:
            self.buffer[self.cursor] = item
            self.cursor = (self.cursor + 1) % self.run.replay

    def config(self) -> dict[str, Any]:
        """The network, the run and the categories."""
        return {
            "model": asdict(self.config_model),
            "run": {k: v for k, v in asdict(self.run).items() if k != "model"},
            "categories": list(self.categories.names),
        }

    def state_dict(self) -> dict[str, Any]:
        """The target network and the RNG (the replay is not kept: a resumed run refills it)."""
        return {
            "target": self.target.state_dict(),
            "rng": self.rng.bit_generator.state,
            "scaled": self.scaled,
            "stops": list(self.stops),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.target.load_state_dict(state["target"])
        self.rng.bit_generator.state = state["rng"]
        self.scaled = bool(state.get("scaled", True))  # a run from before the option had long left its start
        self.stops = [int(v) for v in state.get("stops", (0, 0))]  # a run from before the count: from here on

    def resume_note(self) -> str:
        """What a resumed run does not restore (the loop prints it): the replay buffer.

        At the default capacity the buffer is thousands of local maps (hundreds of MB); it is not written
        every ``checkpoint_every`` updates, and a resumed run refills it from new episodes.
        """
        return (
            f"the replay buffer (up to {self.run.replay} transitions) is not saved: it refills from new episodes, "
            "so the resumed run differs from a straight one from here on"
        )


def train_hspnav(
    run: HSPNavRun,
    out: str | Path,
    iterations: int = 2000,
    seed: int = 0,
    device: str = "cpu",
    minutes: float | None = None,
    quiet: bool = False,
    extend: bool = False,
    snapshot_every: int | None = None,
    threads: int | None = None,
) -> dict[str, Any]:
    """Train (or resume) into ``out``; returns the loop's summary."""
    claim_run(out, "hspnav")
    torch.manual_seed(seed)
    announce("hspnav", f"building {run.envs} objectnav envs, the perception and the knowledge graph", quiet)
    learner = HSPNavLearner(run, device, iterations, seed)
    spec = LoopSpec(
        iterations=iterations,
        minutes=minutes,
        extend=extend,
        snapshot_every=snapshot_every,
        seed=seed,
        device=device,
        lr=run.lr,
        clip=1.0,
        threads=threads,
        checkpoint_every=100,
    )
    learner.target.to(device)
    return train_loop(learner, spec, out, optimizer=learner.optimizer, quiet=quiet, desc="hspnav", system="hspnav")


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) HSPNav's Q-network into ``out``."""
    return Run(Path(out), train_hspnav(project(config, HSPNavRun), out, **config.loop_options()))
