"""The AZHP agent's batch: node features equal the straightforward per-node computation; instructions
kept per slot without gradients decide as freshly encoded ones do, and are re-encoded when the weights
they read change; instructions encoded once with gradients decide and learn as ones encoded at every
decision."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import torch

from kgnav.envs.vector import NavVectorEnv
from kgnav.systems.azhp.agent import AZHPAgent
from kgnav.systems.azhp.control import batch_distances
from kgnav.systems.azhp.model import NODE_EXTRA, AZHPConfig, AZHPModel
from kgnav.systems.azhp.state import EpisodeMemory

SMALL = {"dim": 32, "width": 16, "heads": 4, "layers": 2}
HOUSES = {"seed": 0, "episodes": 40, "per_house": 4, "max_steps": 15}


def _reference_features(ep: EpisodeMemory, obs: dict[str, Any], text_dim: int) -> np.ndarray:
    """One slot's node rows as the agent's docstring defines them, computed node by node."""
    nodes = np.flatnonzero(obs["visited"] | obs["frontier"])
    node = int(obs["node"])
    out = np.zeros((len(nodes), text_dim + NODE_EXTRA), np.float32)
    for i, v in enumerate(nodes):
        count = ep.count[v]
        rel = (ep.map.pos[v] - ep.map.pos[node]) / 10.0
        out[i, :text_dim] = ep.emb[v] / max(count, 1)
        out[i, text_dim:] = [
            obs["visited"][v],
            obs["frontier"][v],
            v == node,
            *rel,
            np.linalg.norm(rel),
            ep.order[v],
            count / 10.0,
            ep.best[v],
            ep.match[v] / max(count, 1),
        ]
    return out


def _run(
    agent: AZHPAgent, venv: NavVectorEnv, steps: int, grad: bool, check: Any = None, update_at: int = -1
) -> list[torch.Tensor]:
    obs, infos = venv.begin([(i, i) for i in range(venv.num_envs)])  # (episode, seed) per slot
    obs, infos = list(obs), list(infos)
    for s in range(venv.num_envs):
        agent.reset(infos[s]["task"], obs[s], s)
    logits, running = [], list(range(venv.num_envs))
    for t in range(steps):
        if t == update_at:  # the weights change in the middle of the episodes
            with torch.no_grad():
                for p in agent.model.parameters():
                    p.mul_(1.5)
        with torch.set_grad_enabled(grad):
            actions, step = agent.act([obs[s] for s in running], [infos[s] for s in running], running)
        if check is not None:
            check(agent, running, [obs[s] for s in running])
        logits.append(step.logits.detach())
        still = []
        for slot, (o, _, term, trunc, info) in zip(running, venv.advance(running, actions), strict=True):
            obs[slot], infos[slot] = o, info
            if not (term or trunc):
                still.append(slot)
        running = still
        if not running:
            break
    return logits


def test_node_features_equal_the_per_node_computation() -> None:
    torch.manual_seed(0)
    venv = NavVectorEnv.make("house", 6, env_kwargs=HOUSES)
    agent = AZHPAgent(AZHPModel(AZHPConfig(**SMALL)), venv.envs[0].unwrapped.vocabulary)
    checked = []

    def check(agent: AZHPAgent, slots: list[int], obs: list[dict[str, Any]]) -> None:
        batch = agent._batch(slots, obs)
        feats, mask = batch["feats"].numpy(), batch["mask"].numpy()
        for r, (s, o) in enumerate(zip(slots, obs, strict=True)):
            ref = _reference_features(agent.episodes[s], o, agent.cfg.text_dim)
            assert mask[r].sum() == len(ref) and not mask[r, len(ref) :].any()
            np.testing.assert_allclose(feats[r, : len(ref)], ref, rtol=1e-6, atol=1e-7)
            assert not feats[r, len(ref) :].any()
            checked.append(len(ref))

    _run(agent, venv, 8, grad=False, check=check)
    assert len(checked) >= 30 and max(checked) > 5  # maps that grew over several steps


def test_kept_instructions_decide_as_fresh_ones_and_follow_weight_changes() -> None:
    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(**SMALL)).eval()
    venv = NavVectorEnv.make("house", 5, env_kwargs=HOUSES)
    vocabulary = venv.envs[0].unwrapped.vocabulary
    for update_at in (-1, 3):
        fresh_agent = AZHPAgent(copy.deepcopy(model), vocabulary)  # every call encodes the instructions
        fresh = _run(fresh_agent, venv, 7, grad=True, update_at=update_at)
        kept_agent = AZHPAgent(copy.deepcopy(model), vocabulary)
        kept = _run(kept_agent, venv, 7, grad=False, update_at=update_at)
        assert len(fresh) == len(kept) >= 5
        for a, b in zip(fresh, kept, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
        assert kept_agent._memory.shape[0] == 5  # one row per slot


def test_kept_instructions_are_encoded_again_when_the_weights_they_read_change() -> None:
    """Only ``token_in`` and the cross-attention in-projections make a kept instruction stale."""
    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(**SMALL)).eval()
    venv = NavVectorEnv.make("house", 3, env_kwargs=HOUSES)
    agent = AZHPAgent(model, venv.envs[0].unwrapped.vocabulary)
    encoded: list[int] = []
    model.token_in.register_forward_hook(lambda m, a, out: encoded.append(out.shape[0]))
    obs, infos = venv.begin([(i, i) for i in range(3)])
    for s in range(3):
        agent.reset(infos[s]["task"], obs[s], s)
    projection = model.navigator.layers[1].multihead_attn

    def replace_token_in() -> None:
        model.token_in[0].weight = torch.nn.Parameter(model.token_in[0].weight.detach().clone())

    changes = [
        (lambda: None, 0),
        (lambda: model.navigator.score[0].weight.mul_(2.0), 0),  # a weight the instruction does not read
        (lambda: model.szp.w_1.weight.mul_(2.0), 0),
        (lambda: projection.in_proj_weight.mul_(1.5), 3),  # in place: its version moves
        (replace_token_in, 3),  # a new tensor, equal values: its identity moves
    ]
    with torch.no_grad():
        agent.act(list(obs), list(infos), [0, 1, 2])
        assert encoded == [3]
        for change, more in changes:
            before = len(encoded)
            change()
            actions, _ = agent.act(list(obs), list(infos), [0, 1, 2])
            assert sum(encoded[before:]) == more
            assert len(actions) == 3


def test_instructions_encoded_once_with_gradients_decide_and_learn_as_fresh_ones() -> None:
    from kgnav.envs.rollout import stream_episodes

    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(**SMALL))
    venv = NavVectorEnv.make("house", 3, env_kwargs=HOUSES)
    vocabulary = venv.envs[0].unwrapped.vocabulary
    runs = []
    for release in (True, False):  # release: every decision encodes its instructions afresh
        agent = AZHPAgent(copy.deepcopy(model), vocabulary)
        encoded: list[int] = []
        agent.model.token_in.register_forward_hook(lambda m, a, out, seen=encoded: seen.append(out.shape[0]))
        logits: list[torch.Tensor] = []

        def decide(
            slots: list[int],
            obs: list[Any],
            infos: list[Any],
            agent: AZHPAgent = agent,
            release: bool = release,
            logits: list[torch.Tensor] = logits,
        ) -> tuple[list[int], Any]:
            if release:
                agent.release()
            actions, step = agent.act(obs, infos, slots)
            logits.append(step.logits)
            return actions, step

        # 7 episodes in 3 slots: slots start episodes while the others go on, and must leave the group
        stream_episodes(
            venv, [(i, i) for i in range(7)], lambda s, o, i, agent=agent: agent.reset(i["task"], o, s), decide
        )
        torch.stack([x[torch.isfinite(x)].sum() for x in logits]).sum().backward()
        grads = [
            agent.model.token_in[0].weight.grad,
            agent.model.navigator.layers[1].multihead_attn.in_proj_weight.grad,
        ]
        runs.append((logits, [g.clone() for g in grads if g is not None], len(encoded)))
    (fresh, fresh_grads, fresh_calls), (kept, kept_grads, kept_calls) = runs
    assert len(fresh) == len(kept) == fresh_calls > 2 * kept_calls  # one encoding per decision, against a few
    for a, b in zip(fresh, kept, strict=True):
        torch.testing.assert_close(a.detach(), b.detach(), rtol=1e-5, atol=1e-5)
    assert len(fresh_grads) == len(kept_grads) == 2
    for a, b in zip(fresh_grads, kept_grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


class _OwnArrays(AZHPAgent):
    """The agent with every episode's memory in its own arrays: each slot read and gathered one at a time."""

    def reset(self, task: Any, obs: Any, slot: int = 0) -> None:
        super().reset(task, obs, slot)
        ep = self.episodes[slot]
        self.episodes[slot] = EpisodeMemory(task, ep.tokens, ep.label_match, self.cfg.text_dim)


def _lockstep(agent: AZHPAgent, venv: NavVectorEnv, episodes: int, learn: bool) -> list[Any]:
    """Every decision's slots, actions, logits and padded node features over a stream of episodes."""
    from kgnav.envs.rollout import stream_episodes

    out: list[Any] = []

    def decide(slots: list[int], obs: list[Any], infos: list[Any]) -> tuple[list[int], Any]:
        feats = agent._batch(slots, obs)["feats"].clone() if not learn else None
        actions, step = agent.act(obs, infos, slots, mode="teacher" if learn else "argmax", learn=learn)
        out.append((list(slots), list(actions), step.logits.detach().clone(), feats, step.teacher.clone()))
        return actions, step

    with torch.set_grad_enabled(learn):
        stream_episodes(venv, [(i, i) for i in range(episodes)], lambda s, o, i: agent.reset(i["task"], o, s), decide)
    return out


@pytest.mark.parametrize(("variant", "learn"), [("full", False), ("heuristic", False), ("full", True)])
def test_shared_blocks_decide_as_per_episode_arrays_bit_for_bit(variant: str, learn: bool) -> None:
    """The batched reads (maps, label sums, gathers, distances) change no bit of any decision."""
    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(variant=variant, **SMALL)).eval()
    wrappers = ["teacher"] if learn else []
    runs = []
    for cls in (AZHPAgent, _OwnArrays):
        venv = NavVectorEnv.make("house", 6, env_kwargs=HOUSES, wrappers=wrappers)
        runs.append(_lockstep(cls(copy.deepcopy(model), venv.envs[0].unwrapped.vocabulary), venv, 14, learn))
    shared, own = runs
    assert len(shared) == len(own) >= 20
    for a, b in zip(shared, own, strict=True):
        assert a[0] == b[0] and a[1] == b[1] and torch.equal(a[4], b[4])
        assert torch.equal(a[2], b[2])
        if a[3] is not None:
            assert torch.equal(a[3], b[3])
    assert len({len(d[0]) for d in shared}) > 1  # slots ended and restarted apart


def test_partition_distances_are_the_straight_line_metres_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    pos = (rng.random((5, 9, 3)) * 30).astype(np.float32)
    rows = [3, 0, 4]
    expected = np.sqrt(((pos[rows, :, None, :] - pos[rows, None, :, :]) ** 2).sum(-1))
    got = batch_distances({"pos": pos}, rows)
    assert got.dtype == np.float32 and np.array_equal(got, expected)
