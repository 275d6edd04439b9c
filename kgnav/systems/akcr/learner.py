"""Training AKCR-AH (and its ablations, and VNLA-Direct) on the shared loop (AKCR-AH Sec. 5.4-5.5).

Each update runs a batch of training episodes in lock-step on ASKNAV's local action layout with student
forcing: the agent samples a_t from p_t, the teacher's shortest-path action a*_t is the label. Where the
variant may ask (AK, NK, VNLA-Direct), the simulated assistant wraps every env with AKCR-AH's four rules
(B0 = 10) and its single-step direct intervention overrides the sampled action, in training as in
evaluation (Sec. 3.4, 5.4). The loss is L = λ1 L_IL + λ2 L_R (Sec. 5.5.3, λ1 = 1, λ2 = 0.8):

- L_IL = −Σ_t log p_t(a*_t), averaged over the batch's decisions (Sec. 5.5.1);
- L_R = −log P^R_I(R*) − Σ_j log P^R_j(R*_j) (Sec. 5.5.2): the instruction's goal room and the room of
  each neighbour direction (and of "here"), averaged over the labelled ones; without a room head
  (VNLA-Direct; NK and NQK on the ``paper`` knowledge path) L_R = 0.

Adam at 1e-4 (Sec. 6.1.2). :func:`train_akcr` writes the run folder (:mod:`kgnav.nn.checkpoint`):
``log.csv`` (il, room, asks per episode, training SR, the enrichment's normalised entropy and the spread of
the room confidence across a state's directions), ``state.pt`` (resumable) and ``weights.safetensors``
with the vocabularies in its header (what ``kgnav run --planner akcr`` loads).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as F

from kgnav.envs.assistant import AskForHelp, Assistant
from kgnav.envs.rollout import run_episodes
from kgnav.envs.vector import NavVectorEnv
from kgnav.nn.checkpoint import claim_run
from kgnav.systems.akcr.model import AKCRConfig, AKCRModel, AKCRVariant
from kgnav.systems.akcr.policy import AKCRPolicy, DataPaths, knowledge_inputs
from kgnav.systems.common import Run
from kgnav.train.loop import train_loop
from kgnav.train.spec import LoopSpec, Update, announce

if TYPE_CHECKING:
    from .config import Config

__all__ = ["AKCRLearner", "AKCRRun", "train", "train_akcr"]


@dataclass(frozen=True)
class AKCRRun:
    """A training run: the model, the environment, the budget.

    Attributes:
        model: The network's configuration (its ``variant`` picks AK, NQ, NK, NQK or VNLA-Direct).
        env: ``make_asknav`` keyword arguments of the training split (the local layout is forced).
        batch: Episodes per update (the paper's 100; smaller on CPU).
        knowledge: Where the knowledge files are.
        room_houses: Training houses whose doors initialise A_R.
        assisted: The share of training episodes in which the assistant may help (1: every one, as the
            paper trains; ours). The others run on the policy's own actions alone, so that it also learns
            the states it reaches without help (what ``AK, no help`` is scored on).
        rollout: The action the training episodes take where the assistant does not step in: ``"sample"``
            a_t ~ p_t (student forcing, Sec. 5.5.1) or ``"greedy"`` argmax p_t, the action evaluation takes
            (DAgger's rule: the states labelled are the ones the greedy policy reaches).
    """

    model: AKCRConfig = field(default_factory=AKCRConfig)
    env: dict[str, Any] = field(default_factory=lambda: {"split": "train", "episodes": None})
    batch: int = 100
    knowledge: str = ""
    room_houses: int = 100
    assisted: float = 1.0
    rollout: Literal["sample", "greedy"] = "sample"

    def env_kwargs(self) -> dict[str, Any]:
        """The training env's arguments, in the local layout."""
        return {**self.env, "actions": "local"}


class AKCRLearner:
    """The :class:`~kgnav.train.loop.Learner` of AKCR-AH; see the module docstring."""

    columns = ("il", "room", "asks", "sr", "agree", "enrichment_entropy", "confidence_spread")

    def __init__(self, run: AKCRRun, seed: int = 0, device: str = "cpu") -> None:
        self.run, self.seed, self.device = run, seed, device
        wrappers = ("teacher", "assistant") if run.model.ask else ("teacher",)
        self.venv = NavVectorEnv.make("asknav", run.batch, env_kwargs=run.env_kwargs(), wrappers=wrappers)
        base: Any = self.venv.envs[0].unwrapped
        vocabulary = base.vocabulary
        houses = [base.tasks.house(h) for h in range(min(run.room_houses, -(-len(base.tasks) // base.tasks.per_house)))]
        torch.manual_seed(seed)
        inputs, self.report = knowledge_inputs(
            vocabulary.labels, vocabulary.rooms, scenes=houses, paths=DataPaths(run.knowledge), top_k=run.model.top_k
        )
        self._model = AKCRModel(run.model, inputs).to(device)
        self.policy = AKCRPolicy(self._model)
        self.room_index = {r: k for k, r in enumerate(vocabulary.rooms)}
        self.rng = np.random.default_rng(seed)
        self.assistants = [_assistant(env) for env in self.venv.envs] if run.model.ask else []
        self.budgets = [a.rules.budget for a in self.assistants]
        self.order: list[int] = []
        self.cursor = 0

    @property
    def model(self) -> nn.Module:
        """The network."""
        return self._model

    def phase(self, iteration: int, budget: int) -> str:
        """One phase: imitation with student forcing (and the assistant where the variant asks)."""
        return "il+room" if self.run.model.knowledge else "il"

    def config(self) -> dict[str, Any]:
        """The run's configuration."""
        return {"run": asdict(self.run), "seed": self.seed}

    def metadata(self) -> dict[str, Any]:
        """What :func:`~kgnav.systems.akcr.policy.load_akcr` needs beside the weights (their header)."""
        return {
            "config": self._model.config.to_dict(),
            "labels": list(self._model.inputs.labels),
            "rooms": list(self._model.inputs.rooms),
            "run": asdict(self.run),
            "seed": self.seed,
        }

    def state_dict(self) -> dict[str, Any]:
        """The episode order and cursor, and the sampling RNG."""
        return {"order": self.order, "cursor": self.cursor, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.order, self.cursor = list(state["order"]), int(state["cursor"])
        self.rng.bit_generator.state = state["rng"]

    def _batch(self) -> list[tuple[int, int]]:
        n = int(self.venv.envs[0].unwrapped.num_episodes)  # type: ignore[attr-defined]
        out = []
        for _ in range(self.run.batch):
            if self.cursor >= len(self.order):
                self.order, self.cursor = self.rng.permutation(n).tolist(), 0
            out.append((self.order[self.cursor], int(self.rng.integers(2**31))))
            self.cursor += 1
        return out

    def update(self, iteration: int, phase: str) -> Update:
        """One batch of episodes, the loss over every decision."""
        episodes = self._batch()
        if self.run.assisted < 1.0:  # this batch's unassisted episodes get no budget
            helped = self.rng.random(len(episodes)) < self.run.assisted
            for assistant, budget, on in zip(self.assistants, self.budgets, helped, strict=False):
                assistant.rules = replace(assistant.rules, budget=budget if on else 0)
        self._model.train()
        il_terms: list[Tensor] = []
        room_terms: list[Tensor] = []
        diagnostics: dict[str, list[Tensor]] = {"enrichment_entropy": [], "confidence_spread": []}
        agree = [0, 0]
        instructions: list[str] = [""] * len(episodes)

        def start(slot: int, observation: Any, info: dict[str, Any]) -> None:
            instructions[slot] = str(info["task"].instruction)

        first = [True]

        def decide(slots: list[int], observations: list[Any], infos: list[dict[str, Any]]) -> tuple[list[int], Any]:
            if first[0]:
                self.policy.begin(instructions)
                first[0] = False
            out = self.policy.step(slots, observations)
            logits = out["logits"]
            teacher = torch.as_tensor([int(i["teacher"].shortest) for i in infos], device=self.device)
            il_terms.append(F.cross_entropy(logits, teacher, reduction="sum"))
            probs = torch.softmax(logits.detach(), dim=-1)
            greedy = self.run.rollout == "greedy"  # else student forcing's sample (Sec. 5.5.1)
            actions = probs.argmax(-1) if greedy else torch.multinomial(probs, 1)[:, 0]
            agree[0] += int((logits.detach().argmax(-1) == teacher).sum())
            agree[1] += len(slots)
            if "room_directions" in out:
                room_terms.append(self._room_loss(out, observations, infos))
            for key, values in diagnostics.items():
                if key in out:
                    values.append(out[key])
            self.venv.set_policy_probs(slots, probs.cpu().numpy())  # what the ask rules read
            return actions.tolist(), None

        traces, steps = run_episodes(self.venv, episodes, start, decide)
        decisions = max(1, agree[1])
        il = torch.stack(il_terms).sum() / decisions
        loss = self.run.model.lambda_il * il
        logs = {"il": float(il.detach()), "agree": agree[0] / decisions}
        if room_terms:
            room = torch.stack(room_terms).mean()
            loss = loss + self.run.model.lambda_room * room
            logs["room"] = float(room.detach())
        for key, values in diagnostics.items():  # 1 = a uniform enrichment; the spread of c_j a state sees
            if values:
                logs[key] = float(torch.cat(values).float().mean())
        finals = [t.final for t in traces]
        logs["sr"] = float(np.mean([f["success"] and f["stopped"] for f in finals]))
        logs["asks"] = float(np.mean([f.get("asks", 0) for f in finals]))
        return Update(loss, logs, env_steps=steps, episodes=len(episodes))

    def _room_loss(self, out: dict[str, Tensor], observations: list[Any], infos: list[dict[str, Any]]) -> Tensor:
        """−log P^R_I(R*) − mean_j log P^R_j(R*_j) over the labelled directions (Sec. 5.5.2)."""
        dev = self.device
        goal = torch.as_tensor([self.room_index.get(i["teacher"].goal_room or "", -1) for i in infos], device=dev)
        lang = F.nll_loss(out["room_instruction"], goal.clamp(min=0), reduction="none")[goal >= 0]
        p_dir = out["room_directions"]  # (B, J, R)
        j = p_dir.shape[1]
        rooms = np.stack([np.append(o["neighbour_rooms"][: j - 1], o["room"][0]) for o in observations])
        target = torch.as_tensor(rooms, device=dev)
        labelled = target >= 0
        vis = F.nll_loss(p_dir.flatten(0, 1), target.clamp(min=0).flatten(), reduction="none").view_as(target)
        lang_term = lang.mean() if lang.numel() else p_dir.sum() * 0
        return lang_term + (vis * labelled).sum() / labelled.sum().clamp(min=1)


def _assistant(env: Any) -> Assistant:
    """The assistant of a wrapped env (the :class:`~kgnav.envs.assistant.AskForHelp` in its chain)."""
    while not isinstance(env, AskForHelp):
        env = env.env
    return env.assistant


def train_akcr(
    run: AKCRRun,
    out: str | Path,
    *,
    iterations: int = 300,
    seed: int = 0,
    device: str = "cpu",
    threads: int | None = None,
    minutes: float | None = None,
    quiet: bool = False,
    extend: bool = False,
    snapshot_every: int | None = None,
) -> dict[str, Any]:
    """Train into the run folder ``out`` (the ``akcr`` planner loads it); write ``out/summary.json``."""
    folder = claim_run(out, "akcr")
    announce(f"akcr {run.model.variant}", f"building {run.batch} ASKNAV envs and the knowledge inputs", quiet)
    learner = AKCRLearner(run, seed, device)
    spec = LoopSpec(
        iterations=iterations,
        minutes=minutes,
        extend=extend,
        snapshot_every=snapshot_every,
        seed=seed,
        device=device,
        threads=threads,
        clip=5.0,
        lr=run.model.lr,
        weight_decay=0.0,
    )
    opt = torch.optim.Adam(learner.model.parameters(), lr=run.model.lr)  # Sec. 6.1.2
    summary = train_loop(
        learner, spec, folder, optimizer=opt, quiet=quiet, desc=f"akcr {run.model.variant}", system="akcr"
    )
    summary |= {"variant": run.model.variant, "knowledge": learner.report}
    (folder / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


def tiny_run(variant: AKCRVariant = "AK", **model: Any) -> AKCRRun:
    """A run small enough for tests (a few houses, small widths)."""
    cfg = replace(AKCRConfig(variant=variant), width=32, hidden=32, confidence=8, heads=2, **model)
    return AKCRRun(model=cfg, env={"split": "train", "episodes": 40, "per_house": 10}, batch=4, room_houses=4)


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) AKCR-AH into ``out``; then score ``config.eval``'s splits (``eval_<split>.json``)."""
    from kgnav.systems.akcr.evaluate import evaluate_akcr

    env = {"split": "train", "episodes": config.episodes, "seed": config.house_seed}
    run_config = AKCRRun(
        model=config.model,
        env=env,
        batch=config.model.batch,
        knowledge=config.knowledge,
        room_houses=config.room_houses,
        assisted=config.assisted,
        rollout=config.rollout,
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
