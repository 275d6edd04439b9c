"""The AKCR-AH agent: a trained model (``kgnav train akcr``) behind the agent contract.

``kgnav run --env asknav --planner akcr --checkpoint RUN [--actions local] [--wrapper assistant]
[--lockstep B]``. The model decides in ASKNAV's local layout (a neighbour slot, stay, stop) greedily
(a_t = argmax p_t, AKCR-AH Sec. 3.3); in the global layout its choice is translated (a neighbour's node
id; stay is a move to the current node, which the env counts as a step in place).
:attr:`AKCRPlanner.action_probs` is p_t in the env's layout (per slot: :attr:`AKCRPlanner.slot_action_probs`),
so the assistant's "uncertain" and "arrive" rules read it. A checkpoint whose label vocabulary or room set
differs from the env's is refused with a :class:`~kgnav.errors.ConfigError` naming both.

The planner is a :class:`~kgnav.contract.SlotAgent`: with ``--lockstep B`` it decides for ``B`` episodes
in one forward a step, each as it would alone (:class:`~kgnav.systems.akcr.policy.SlotPolicy`); one
episode at a time is slot 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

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
        from kgnav.systems.akcr.policy import SlotPolicy, load_akcr

        self.where = str(checkpoint)
        self.model, self.saved = load_akcr(checkpoint, device=device, allow_partial=allow_partial)
        with torch.no_grad():
            self.policy = SlotPolicy(self.model, self.model.external_features())
        self.action_probs: NDArray[np.float64] | None = None
        self.slot_action_probs: list[NDArray[np.float64]] = []

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Check the vocabularies, encode the instruction, empty the memory."""
        self.reset_slot(0, task, observation, info, seed=seed)

    def reset_slot(
        self, slot: int, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None
    ) -> None:
        """Start an episode in ``slot`` (checked as :meth:`reset`)."""
        from kgnav.systems.akcr.policy import check_vocabulary

        super().reset(task, observation, info, seed=seed)
        check_vocabulary(self.saved, task, self.where)
        self.local = task.neighbour_actions > 0
        self.degree = task.max_degree
        with torch.no_grad():
            self.policy.reset(slot, task.instruction)

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The most probable action (p_t kept in :attr:`action_probs`)."""
        action = self.act_slots([0], [observation], [info])[0]
        self.action_probs = self.slot_action_probs[0]
        return action

    def act_slots(
        self, slots: Sequence[int], observations: Sequence[Obs], infos: Sequence[dict[str, Any]]
    ) -> list[int]:
        """The most probable action of each running slot, one batched forward (p_t in :attr:`slot_action_probs`)."""
        with torch.no_grad():
            logits = self.policy.step(list(slots), [self._local_view(o) for o in observations])
        probs = torch.softmax(logits, dim=-1).cpu().numpy().astype(np.float64)
        actions, self.slot_action_probs = [], []
        for p, observation in zip(probs, observations, strict=True):
            action, full = self._translate(p, observation)
            actions.append(action)
            self.slot_action_probs.append(full)
        return actions

    def _local_view(self, observation: Obs) -> Obs:
        if self.local:
            return observation
        mask = np.zeros(self.degree + 2, np.int8)  # the local layout's mask: neighbour slots, stay, stop
        mask[: self.degree] = observation["neighbours"] >= 0
        mask[self.degree :] = 1
        return {**observation, "action_mask": mask}

    def _translate(self, p: NDArray[np.float64], observation: Obs) -> tuple[int, NDArray[np.float64]]:
        """The env's action for the local choice argmax p, and p in the env's layout."""
        choice = int(p.argmax())
        if self.local:
            return choice, p
        nbrs = observation["neighbours"]
        full = np.zeros(self.task.num_actions)
        moves = nbrs >= 0
        full[nbrs[moves]] = p[: self.degree][moves]
        full[int(observation["node"])] += p[self.degree]  # stay: a move to where it stands
        full[self.task.stop_action] += p[self.degree + 1]
        full /= full.sum()
        if choice < self.degree:
            return int(nbrs[choice]), full
        return (int(observation["node"]) if choice == self.degree else self.task.stop_action), full


PLANNER = AKCRPlanner
"""The planner ``kgnav run --planner akcr`` builds (the registry finds it here by name)."""
