"""The HSPNav agent: a trained sub-goal Q-network (``kgnav train hspnav``) behind the agent contract.

``kgnav run --env objectnav --actions subgoal --planner hspnav --checkpoint RUN``. Each step the frame is
fused into the episode's map, the local map and the GSP are built
(:class:`~kgnav.planners.hspnav_perception.HSPNavPerception`), and the agent stops when the stop check
fires, else moves towards the pixel of the highest Q (the centre pixel excluded). The env's local map must
be the network's M × M (the subgoal layout); anything else is refused at reset with
:class:`~kgnav.errors.IncompatibleAgent` saying what it needs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.contract import Requirements, TaskSpec
from kgnav.errors import ConfigError, IncompatibleAgent

from .base import Obs, Planner

__all__ = ["HSPNavPlanner"]


class HSPNavPlanner(Planner):
    """Greedy HSPNav (or −GSP) from a trained run.

    Args:
        checkpoint: A ``kgnav train hspnav`` run folder or its ``checkpoint.pt``.
        device: ``"cpu"`` or ``"cuda"``.
    """

    name = "hspnav"
    needs = Requirements(kinds=("objectnav",))

    def __init__(self, checkpoint: str | Path, device: str = "cpu") -> None:
        from kgnav.envs.completion import CompletionCategories
        from kgnav.envs.objectnav import ObjectNavTasks
        from kgnav.nn.checkpoint import read_checkpoint
        from kgnav.nn.hspnav import HSPNavConfig, HSPNavNet

        saved = read_checkpoint(checkpoint, what="HSPNav checkpoint", device=device)
        learner = saved.get("run", {}).get("learner", {})
        if "categories" not in learner or "map_size" not in learner.get("model", {}):
            raise ConfigError("checkpoint", str(checkpoint), fix="a run folder of `kgnav train hspnav`")
        self.config = HSPNavConfig(**learner["model"])
        self.run = learner["run"]
        self.net = HSPNavNet(self.config).to(device)
        self.net.load_state_dict(saved["model"])
        self.net.eval()
        self.device = device
        tasks = ObjectNavTasks(seed=int(self.run["seed"]))
        self.categories = CompletionCategories.from_houses(tasks, range(int(self.run["category_houses"])),
                                                           k=self.config.classes)  # fmt: skip
        if list(self.categories.names) != learner["categories"]:
            raise ConfigError("categories", "differ from the checkpoint's", fix="the kgnav version it was trained with")

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Check the layout, start the episode's map."""
        from .hspnav_perception import HSPNavPerception, hspnav_knowledge

        super().reset(task, observation, info, seed=seed)
        m = self.config.map_size
        if task.num_actions != m * m:
            raise IncompatibleAgent(self.name, task.kind, [f"the subgoal layout with a {m} x {m} local map "
                                                           f"(--actions subgoal, local_map={m})"])  # fmt: skip
        relations, encoding = hspnav_knowledge()
        self.perception = HSPNavPerception(self.categories, task.vocabulary.labels, m, relations=relations,
                                           encoding=encoding)  # fmt: skip
        pose = (float(observation["pose"][0]), float(observation["pose"][1]), float(observation["pose"][2]))
        self.perception.reset(pose, int(observation["goal"]))

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """Stop when the stop check fires, else the best pixel."""
        from .hspnav_perception import batch_states, masked_q

        state = self.perception.observe(observation)
        if state.goal_seen:
            return int(self.task.stop_action)
        with torch.no_grad():
            q = masked_q(self.net(**batch_states([state], self.config.classes, self.device)), self.config.map_size)
        self.q = q[0].cpu().numpy().astype(np.float32)
        return int(self.q.argmax())
