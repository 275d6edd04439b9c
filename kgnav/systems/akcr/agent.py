"""The AKCR-AH agent: a trained model (``kgnav train akcr``) behind the agent contract.

``kgnav run --env asknav --planner akcr --checkpoint RUN [--actions local] [--wrapper assistant]``. The
model decides in ASKNAV's local layout (a neighbour slot, stay, stop) greedily (a_t = argmax p_t,
AKCR-AH Sec. 3.3); in the global layout its choice is translated (a neighbour's node id; stay is a move
to the current node, which the env counts as a step in place). :attr:`AKCRPlanner.action_probs` is p_t
in the env's layout, so the assistant's "uncertain" and "arrive" rules read it. A checkpoint whose label
vocabulary or room set differs from the env's is refused with a :class:`~kgnav.errors.ConfigError`
naming both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.contract import Requirements, TaskSpec
from kgnav.planners.base import Obs, Planner

__all__ = ["PLANNER", "AKCRPlanner"]


class AKCRPlanner(Planner):
    """Greedy AKCR-AH (or an ablation / VNLA-Direct) from a trained run.

    Args:
        checkpoint: A ``kgnav train akcr`` run folder.
        device: ``"cpu"`` or ``"cuda"``.
        allow_partial: Load a run that has not finished its budget.
    """

    name = "akcr"
    needs = Requirements(kinds=("asknav",))

    def __init__(self, checkpoint: str | Path, device: str = "cpu", allow_partial: bool = False) -> None:
        from kgnav.systems.akcr.policy import AKCRPolicy, load_akcr

        self.where = str(checkpoint)
        self.model, self.saved = load_akcr(checkpoint, device=device, allow_partial=allow_partial)
        self.policy = AKCRPolicy(self.model)
        with torch.no_grad():
            self.external = self.model.external_features()
        self.action_probs: np.ndarray | None = None

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Check the vocabularies, encode the instruction, empty the memory."""
        from kgnav.systems.akcr.policy import check_vocabulary

        super().reset(task, observation, info, seed=seed)
        check_vocabulary(self.saved, task, self.where)
        self.local = task.neighbour_actions > 0
        self.degree = task.max_degree
        with torch.no_grad():
            self.policy.begin([task.instruction], self.external)

    def _local_view(self, observation: Obs) -> Obs:
        if self.local:
            return observation
        mask = np.zeros(self.degree + 2, np.int8)  # the local layout's mask: neighbour slots, stay, stop
        mask[: self.degree] = observation["neighbours"] >= 0
        mask[self.degree :] = 1
        return {**observation, "action_mask": mask}

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The most probable action (p_t kept in :attr:`action_probs`)."""
        with torch.no_grad():
            logits = self.policy.step([0], [self._local_view(observation)])["logits"][0]
        p = torch.softmax(logits, dim=-1).cpu().numpy().astype(np.float64)
        choice = int(p.argmax())
        if self.local:
            self.action_probs = p
            return choice
        nbrs = observation["neighbours"]
        full = np.zeros(self.task.num_actions)
        moves = nbrs >= 0
        full[nbrs[moves]] = p[: self.degree][moves]
        full[int(observation["node"])] += p[self.degree]  # stay: a move to where it stands
        full[self.task.stop_action] += p[self.degree + 1]
        self.action_probs = full / full.sum()
        if choice < self.degree:
            return int(nbrs[choice])
        return int(observation["node"]) if choice == self.degree else self.task.stop_action


PLANNER = AKCRPlanner
"""The planner ``kgnav run --planner akcr`` builds (the registry finds it here by name)."""
