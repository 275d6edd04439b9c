"""The SF-ODNav planner: greedy on Q(s, a) = ψ(s, a)ᵀ ψ(g, stay) (SF-ODNav eq. 10) from a trained run.

``kgnav run --env grid --world env1 --planner sfodnav --checkpoint RUN`` (a ``kgnav train sfodnav`` run
folder). The goal's successor features are computed once per episode from the goal image; each step
embeds the current image and takes the action of largest Q. The checkpoint is tied to the world its
successor features learnt and to its image size: another world, palette or image size is refused with a
:class:`~kgnav.errors.ConfigError` naming both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.contract import Requirements, TaskSpec
from kgnav.graph.grid import STAY
from kgnav.planners.base import Obs, Planner

__all__ = ["PLANNER", "SFODNavPlanner"]


class SFODNavPlanner(Planner):
    """Greedy successor-feature navigation towards the goal image.

    Args:
        checkpoint: A ``kgnav train sfodnav`` run folder.
        device: ``"cpu"`` or ``"cuda"``.
        allow_partial: Load a run that has not finished its budget.
    """

    name = "sfodnav"
    needs = Requirements(kinds=("grid",))

    def __init__(self, checkpoint: str | Path, device: str = "cpu", allow_partial: bool = False) -> None:
        from kgnav.systems.sfodnav.model import load_sfodnav

        self.where = str(checkpoint)
        self.model = load_sfodnav(checkpoint, device=device, allow_partial=allow_partial)
        self.goal = torch.zeros(0)

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Check the world and image size, then compute ψ(g, stay)."""
        from kgnav.systems.sfodnav.model import check_matches

        super().reset(task, observation, info, seed=seed)
        check_matches(self.model, task.scene, observation["image"].shape, self.where)
        self.goal = self.model.psi(np.asarray(observation["goal"])[None])[0, STAY]

    def q_values(self, observation: Obs) -> torch.Tensor:
        """Q(s, ·) of the current image (eq. 10)."""
        psi = self.model.psi(np.asarray(observation["image"])[None])[0]
        return psi @ self.goal

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The greedy action among the valid ones (``info["valid_actions"]``, where the env gives it)."""
        q = self.q_values(observation)
        valid = info.get("valid_actions")
        if valid is not None:
            q = q.masked_fill(~torch.as_tensor(np.asarray(valid, bool)), float("-inf"))
        return int(q.argmax())


PLANNER = SFODNavPlanner
"""The planner ``kgnav run --planner sfodnav`` builds (the registry finds it here by name)."""
