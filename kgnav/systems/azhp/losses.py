"""AZHP's losses: imitation + auxiliary zone losses (AZHP eqs. 12-15) and hierarchical TD (eqs. 1-4).

:mod:`kgnav.systems.azhp.learner` turns the :class:`~kgnav.systems.azhp.agent.AZHPStep` records of each update's
episodes into these terms; its docstring gives the whole objective.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor
from torch.nn.utils.rnn import pad_sequence

from kgnav.envs.rollout import EpisodeTrace
from kgnav.systems.azhp.agent import IGNORE, AZHPStep

__all__ = ["auxiliary_losses", "batch_td_losses", "episode_steps", "imitation_losses", "label_rates", "td_losses"]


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
    """L_zp (eq. 12), L_zs (eq. 13) and L_ssm over a batch's decisions (means).

    L_ssm is class-balanced: "switch" labels are 2-24 % of the rows, so the plain binary cross-entropy
    settles the switch probability below its 0.5 threshold on nearly every input (a trained full run
    switched on 0.0 % of val_unseen decisions, issue 43); each switch row is weighted by the batch's
    keep / switch ratio (``pos_weight``), which is the balanced loss. Rows of a partition with one zone
    are not in it (their label is always "keep"; the authors' pre-training loss keeps them and is not
    balanced).
    """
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
        positives = float(labels.sum())
        weight = (len(labels) - positives) / positives if positives else 1.0  # the two classes weigh the same
        out["ssm"] = F.binary_cross_entropy_with_logits(logits, labels, pos_weight=logits.new_tensor(weight))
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
    say "switch", and high-level decisions; and how often GZS's arg-max is L_zs's label (``zs_acc``)
    against a uniform pick among each row's zones (``zs_chance``).
    """
    decisions = sum(len(s.slots) for s in steps)
    if not decisions:
        return {}
    ssm = [label for s in steps for _, label in s.ssm]
    zs = [(scores.detach(), label) for s in steps for scores, label in s.zs]
    hits = [float(int(scores.argmax()) == label) for scores, label in zs]
    chance = [1.0 / float(torch.isfinite(scores).sum().clamp(min=1)) for scores, _ in zs]
    return {
        "zs_acc": float(np.mean(hits)) if hits else float("nan"),
        "zs_chance": float(np.mean(chance)) if chance else float("nan"),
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
