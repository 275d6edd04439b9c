"""The HSPNav agent: a trained sub-goal Q-network (``kgnav train hspnav``) behind the agent contract.

``kgnav run --env objectnav --actions subgoal --planner hspnav --checkpoint RUN``. Each step the frame is
fused into the episode's map, the local map and the GSP are built
(:class:`~kgnav.systems.hspnav.perception.HSPNavPerception`), and the agent stops when the stop check
fires, else moves towards the pixel of the highest Q (the centre pixel excluded; with ``recover``, also the
directions that just got nowhere: :class:`~kgnav.systems.hspnav.perception.BlockedDirections`). The env's
local map must
be the network's M × M (the subgoal layout); anything else is refused at reset with
:class:`~kgnav.errors.IncompatibleAgent` saying what it needs. With ``kgnav run --lockstep B`` it is a
:class:`~kgnav.contract.SlotAgent`: B episodes step together and one forward pass decides for all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.contract import Requirements, TaskSpec
from kgnav.errors import ConfigError, IncompatibleAgent
from kgnav.planners.base import Obs, Planner

__all__ = ["PLANNER", "HSPNavPlanner", "HSPNavSubgoalPolicy", "load_hspnav"]


def load_hspnav(
    checkpoint: str | Path, device: str = "cpu", allow_partial: bool = False
) -> tuple[Any, Any, dict[str, Any], Any]:
    """The trained network of a ``kgnav train hspnav`` run, its config, its run and its 40 categories."""
    from kgnav.envs.completion import CompletionCategories
    from kgnav.envs.objectnav_tasks import ObjectNavTasks
    from kgnav.nn.checkpoint import read_run
    from kgnav.systems.hspnav.model import HSPNavConfig, HSPNavNet

    saved = read_run(checkpoint, what="HSPNav model", device=device, system="hspnav", allow_partial=allow_partial)
    learner = saved.get("run", {}).get("learner", {})
    if (
        "categories" not in learner
        or "map_size" not in learner.get("model", {})
        or "eps_end" not in learner.get("run", {})
    ):
        raise ConfigError("checkpoint", str(checkpoint), fix="a run folder of `kgnav train hspnav`")
    older = {
        "map_blocks": 0,
        "goal_input": "token",
        "self_loops": False,
        "log_counts": False,
    }  # what runs from before each option had
    config = HSPNavConfig(**{**older, **learner["model"]})
    run = learner["run"]
    net = HSPNavNet(config).to(device)
    net.load_state_dict(saved["model"])
    net.eval()
    classes = ObjectNavTasks(seed=int(run["seed"])).classes  # the house vocabulary; no house is drawn
    return net, config, run, CompletionCategories.from_names(learner["categories"], classes)


class HSPNavPlanner(Planner):
    """Greedy HSPNav (or −GSP) from a trained run.

    Args:
        checkpoint: A ``kgnav train hspnav`` run folder.
        device: ``"cpu"`` or ``"cuda"``.
        policy: ``"greedy"`` (the highest Q), or ``"random"``: a uniformly random pixel (the centre excluded)
            with the same perception and stop check — Table I's random baseline, the ε = 1 policy.
        recover: Skip directions that got nowhere until the robot moves (greedy only; default off: the
            policy as trained).
    """

    name = "hspnav"
    needs = Requirements(kinds=("objectnav",))

    def __init__(
        self,
        checkpoint: str | Path,
        device: str = "cpu",
        policy: str = "greedy",
        recover: bool = False,
        allow_partial: bool = False,
    ) -> None:
        if policy not in ("greedy", "random"):
            raise ConfigError("policy", policy, fix="'greedy' or 'random'")
        self.net, self.config, self.run, self.categories = load_hspnav(checkpoint, device, allow_partial)
        self.device, self.policy, self.recover = device, policy, recover
        self._slots: dict[int, _Slot] = {}
        self._knowledge: tuple[Any, Any] | None = None  # the relations and embeddings, read once
        self.completion = None
        if self.run.get("completion"):  # the SMCN the run trained with completes the local map here too
            from kgnav.systems.hspnav.learner import load_completion

            self.completion = load_completion(self.run["completion"], self.categories, device)

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Check the layout, start the episode's map."""
        super().reset(task, observation, info, seed=seed)
        self.reset_slot(-1, task, observation, info, seed=seed)

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """Stop when the stop check fires, else the best pixel."""
        return self.act_slots([-1], [observation], [info])[0]

    def reset_slot(
        self, slot: int, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None
    ) -> None:
        """Start an episode in ``slot`` (``kgnav run --lockstep B``): its own map, rng and blocked directions."""
        from kgnav.contract import require
        from kgnav.systems.hspnav.perception import BlockedDirections, HSPNavPerception, hspnav_knowledge

        require(self.name, self.needs, task, info)
        m = self.config.map_size
        if task.num_actions != m * m:
            raise IncompatibleAgent(
                self.name,
                task.kind,
                [f"the subgoal layout with a {m} x {m} local map (--actions subgoal, local_map={m})"],
            )
        if self._knowledge is None:
            self._knowledge = hspnav_knowledge()
        relations, encoding = self._knowledge
        perception = HSPNavPerception(
            self.categories,
            task.vocabulary.labels,
            m,
            completion=self.completion,
            top_k=int(self.run.get("top_k", 1)),
            relations=relations,
            encoding=encoding,
            gsp=self.config.gsp and self.policy == "greedy",
        )
        pose = (float(observation["pose"][0]), float(observation["pose"][1]), float(observation["pose"][2]))
        perception.reset(pose, int(observation["goal"]))
        blocked = BlockedDirections(m) if self.recover else None
        self._slots[slot] = _Slot(task, perception, blocked, np.random.default_rng(seed))
        if slot == -1:
            self.perception = perception

    def act_slots(
        self, slots: Sequence[int], observations: Sequence[Obs], infos: Sequence[dict[str, Any]]
    ) -> list[int]:
        """Each running slot's action; the network's Q-maps of all that need one in one batched forward."""
        from kgnav.systems.hspnav.perception import batch_states, masked_q, random_subgoal

        m = self.config.map_size
        actions: dict[int, int] = {}
        asks: list[tuple[int, Any]] = []
        for slot, observation in zip(slots, observations, strict=True):
            run = self._slots[slot]
            state = run.perception.observe(observation)
            if state.goal_seen:
                actions[slot] = int(run.task.stop_action)
            elif self.policy == "random":
                actions[slot] = random_subgoal(run.rng, m)
            elif run.last is not None and state.same_input(run.last[0]):  # e.g. a blocked move: the same Q
                run.q = run.last[1]
            else:
                asks.append((slot, state))
        if asks:
            with torch.no_grad():
                q = masked_q(self.net(**batch_states([st for _, st in asks], self.config.classes, self.device)), m)
            for k, (slot, state) in enumerate(asks):
                self._slots[slot].last = (state, q[k : k + 1])
                self._slots[slot].q = q[k : k + 1]
        for slot, observation in zip(slots, observations, strict=True):
            if slot in actions:
                continue
            run = self._slots[slot]
            assert run.q is not None
            if run.blocked is not None:
                pose = (float(observation["pose"][0]), float(observation["pose"][1]), float(observation["pose"][2]))
                actions[slot] = run.blocked.choose(run.q[0], pose)
            else:
                actions[slot] = int(run.q[0].argmax())
            if slot == -1:
                self.q = run.q[0].cpu().numpy().astype(np.float32)
        return [actions[slot] for slot in slots]


@dataclass
class _Slot:
    """One episode's state in :class:`HSPNavPlanner`: its task, map, rng, blocked directions, last Q-map."""

    task: TaskSpec
    perception: Any
    blocked: Any
    rng: np.random.Generator
    last: tuple[Any, torch.Tensor] | None = None
    q: torch.Tensor | None = None


class HSPNavSubgoalPolicy:
    """The trained network as the sub-goal service's policy (``kgnav serve --checkpoint RUN``).

    The posted local map is the network's M × M in its 40 categories (``GET /v1/version`` lists them); a
    posted global map (with ``global_origin``) gives the GSP, none an empty one (the −GSP network ignores
    it, and it is not built). The target must be one of
    HSPNav's 7 goal categories.
    """

    name = "hspnav"

    def __init__(self, checkpoint: str | Path, device: str = "cpu", allow_partial: bool = False) -> None:
        from kgnav.systems.hspnav.perception import hspnav_knowledge

        self.net, self.config, self.run, self.categories = load_hspnav(checkpoint, device, allow_partial)
        self.device = device
        self.relations, encoding = hspnav_knowledge()
        from kgnav.knowledge.hspnav import CategoryEmbedding

        self.embed = CategoryEmbedding(encoding)
        self.aliases = {n: self.embed.relation_name(n) for n in self.categories.names}
        self.map_size = self.config.map_size

    def choose(
        self,
        labels: np.ndarray,
        target: int,
        unknown: int,
        resolution: float,
        *,
        global_map: np.ndarray | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> Any:
        """The pixel of the highest Q (the centre excluded)."""
        state = self.prepare(labels, target, unknown, resolution, global_map=global_map, pose=pose, origin=origin)
        return self.choose_prepared([state])[0]

    def prepare(
        self,
        labels: np.ndarray,
        target: int,
        unknown: int,
        resolution: float,
        *,
        global_map: np.ndarray | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> Any:
        """One request as the network's state: the local map, the goal and the GSP in the robot's frame."""
        from kgnav.goals import GOALS
        from kgnav.systems.hspnav.perception import HSPNavState, gsp_arrays

        name = self.categories.names[target]
        if name not in GOALS:
            raise ValueError(f"target: {name!r}; the model was trained for {', '.join(GOALS)}")
        m = self.map_size
        if labels.shape != (m, m):
            raise ValueError(f"local_map.shape: {list(labels.shape)}; the model's local map is [{m}, {m}]")
        if global_map is not None and self.config.gsp:  # the −GSP network reads no graph: none is built
            top = np.where(global_map >= unknown, -1, global_map.astype(np.int16)).astype(np.int16)
            x, ei, ea = gsp_arrays(
                top, self.categories.names, self.relations, self.aliases, self.embed, resolution, origin, pose
            )
        else:
            x, ei, ea = gsp_arrays(
                np.full((1, 1), -1, np.int16), self.categories.names, {}, {}, self.embed, resolution, origin, pose
            )
        return HSPNavState(labels.astype(np.uint8), GOALS.index(name), x, ei, ea)

    def choose_prepared(self, prepared: list[Any]) -> list[Any]:
        """One forward pass for every prepared state (no autograd): the highest-Q pixel of each."""
        from kgnav.planners.subgoal import SubgoalChoice
        from kgnav.systems.hspnav.perception import batch_states, masked_q

        m = self.map_size
        with torch.inference_mode():
            q = masked_q(self.net(**batch_states(prepared, self.config.classes, self.device)), m)
        best = q.argmax(dim=1).tolist()
        top = q.gather(1, q.argmax(dim=1, keepdim=True))[:, 0].tolist()
        return [SubgoalChoice(k // m, k % m, float(v), "q-map") for k, v in zip(best, top, strict=True)]


PLANNER = HSPNavPlanner
"""The planner ``kgnav run --planner hspnav`` builds (the registry finds it here by name)."""
