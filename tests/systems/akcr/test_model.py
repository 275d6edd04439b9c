"""AKCR-AH's operators: the external GCN, the sampled internal graph and its fusion, the model's step."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import torch

from kgnav.knowledge.detector_graphs import gcn_normalise
from kgnav.nn.knowledge_gcn import ExternalGCN, InternalKnowledge
from kgnav.systems.akcr.inputs import KnowledgeInputs, Memory
from kgnav.systems.akcr.model import GEOMETRY, AKCRConfig, AKCRModel

C, N, D, H = 12, 20, 16, 8


def _graph(seed: int = 0) -> tuple[sp.csr_matrix, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = sp.random(N, N, density=0.2, random_state=seed, format="csr")
    return gcn_normalise(a), rng.normal(size=(N, D)).astype(np.float32)


def test_external_gcn_is_the_dense_formula() -> None:
    torch.manual_seed(0)
    a, x = _graph()
    gcn = ExternalGCN(a, x, dim=D, layers=2)
    out = gcn()
    dense = torch.as_tensor(a.toarray(), dtype=torch.float32)
    h = torch.as_tensor(x)
    for k, layer in enumerate(gcn.layers):
        h = torch.relu(dense @ (h @ layer.weight.T))  # δ(Â H W)
        assert torch.allclose(out[k + 1], h, atol=1e-5)


def _internal() -> tuple[InternalKnowledge, list[torch.Tensor]]:
    torch.manual_seed(0)
    a, x = _graph()
    external = [t.detach() for t in ExternalGCN(a, x, dim=D)()]
    start = gcn_normalise(sp.random(C, C, density=0.4, random_state=1)).toarray()
    return InternalKnowledge(start, external[0][:C].numpy(), hidden=H, dim=D), external


def test_fusion_weights_sum_to_one_and_gradients_reach_only_the_sampled_cells() -> None:
    internal, external = _internal()
    classes = torch.tensor([[3, 7, 1, -1], [0, 5, -1, -1]])
    out, alpha = internal(classes, torch.randn(2, H), external)
    assert out.shape == (2, 4, D) and alpha.shape == (2, 4, 2, 2)
    assert torch.allclose(alpha.sum(-1), torch.ones(2, 4, 2))
    assert (out[0, 3] == 0).all() and (out[1, 2:] == 0).all()  # padding
    out.sum().backward()
    sampled = {3, 7, 1, 0, 5}
    rows = set(torch.nonzero(internal.h.grad.abs().sum(1)).flatten().tolist())
    assert rows and rows <= sampled
    cells = {tuple(c) for c in torch.nonzero(internal.a.grad).tolist()}
    allowed = {(i, j) for group in ([3, 7, 1], [0, 5]) for i in group for j in group}
    assert cells and cells <= allowed  # A_I[X, X] only: never across agents, never unsampled


def test_permutation_equivariance_over_the_sampled_classes() -> None:
    internal, external = _internal()
    h = torch.randn(1, H)
    classes = torch.tensor([[3, 7, 1, 9]])
    perm = torch.tensor([2, 0, 3, 1])
    out, alpha = internal(classes, h, external)
    out_p, alpha_p = internal(classes[:, perm], h, external)
    assert torch.allclose(out[:, perm], out_p, atol=1e-6) and torch.allclose(alpha[:, perm], alpha_p, atol=1e-6)


def _inputs(labels: int = 6, rooms: int = 3) -> KnowledgeInputs:
    rng = np.random.default_rng(0)
    a, x = _graph()
    return KnowledgeInputs(
        labels=tuple(f"l{i}" for i in range(labels)),
        rooms=tuple(f"r{i}" for i in range(rooms)),
        label_features=rng.normal(size=(labels, 10)).astype(np.float32),
        label_classes=np.array([0, 3, 5, -1, 7, 3]),
        node_features=x,
        external=a,
        internal=gcn_normalise(sp.random(C, C, density=0.4, random_state=1)).toarray().astype(np.float32),
        room_transitions=np.full((rooms, rooms), 1 / rooms),
        token_dim=10,
    )


def _obs(rng: np.random.Generator, degree: int = 4, slots: int = 3) -> dict[str, np.ndarray]:
    nbrs = np.full(degree, -1)
    k = int(rng.integers(1, degree + 1))
    nbrs[:k] = rng.integers(0, 50, k)
    labels = rng.integers(-1, 6, (degree, slots))
    labels[k:] = -1
    mask = np.zeros(degree + 2, np.int8)
    mask[:k], mask[degree:] = 1, 1
    return {
        "neighbours": nbrs,
        "visited": rng.integers(0, 2, 50).astype(np.int8),
        "labels": rng.integers(-1, 6, slots),
        "neighbour_labels": labels,
        "neighbour_geometry": rng.normal(size=(degree, 3)).astype(np.float32),
        "label_distances": rng.uniform(0, 6, slots).astype(np.float32),
        "neighbour_label_distances": rng.uniform(0, 6, (degree, slots)).astype(np.float32),
        "action_mask": mask,
        "neighbour_rooms": rng.integers(-1, 3, degree),
        "room": np.array([1]),
    }


@pytest.mark.parametrize("path", ["routed", "paper"])
@pytest.mark.parametrize("variant", ["AK", "NK", "vnla-direct"])
def test_a_step_scores_only_the_valid_actions(variant: str, path: str) -> None:
    torch.manual_seed(0)
    cfg = AKCRConfig(variant=variant, width=D, hidden=H, confidence=4, heads=2, max_tokens=6, knowledge_path=path)
    model = AKCRModel(cfg, _inputs())
    rng = np.random.default_rng(1)
    obs = [_obs(rng) for _ in range(3)]
    words = model.encode_instructions([rng.normal(size=(n, 10)).astype(np.float32) for n in (3, 5, 1)])
    memory = Memory()
    out = model.step(model.featurise(obs), words, model.initial_state(3), memory, model.external_features())
    mask = torch.as_tensor(np.stack([o["action_mask"] for o in obs]), dtype=torch.bool)
    assert torch.isfinite(out["logits"][mask]).all() and torch.isinf(out["logits"][~mask]).all()
    rooms = variant == "AK" or (variant == "NK" and path == "routed")  # routed NK keeps the room reasoning
    assert ("room_directions" in out) == rooms and memory.steps == 1
    assert ("enrichment_entropy" in out) == (variant == "AK")
    out["logits"][mask].sum().backward()


def test_ak_is_nk_plus_the_external_graph() -> None:
    """The ablation removes one thing: NK's parameters are AK's without the external GCN and W_f."""
    torch.manual_seed(0)
    names = {}
    for variant in ("AK", "NK"):
        cfg = AKCRConfig(variant=variant, width=D, hidden=H, confidence=4, heads=2, max_tokens=6)
        names[variant] = {n for n, _ in AKCRModel(cfg, _inputs()).named_parameters()}
    assert names["NK"] < names["AK"]
    extra = {n.split(".")[0] if not n.startswith("internal.") else n for n in names["AK"] - names["NK"]}
    assert extra == {"external", "w_f", "internal.query.weight"}


def test_the_routed_enrichment_keeps_the_query_and_the_room_confidence_is_centred() -> None:
    """Î^o + enrichment (a residual), and c_j = log s_j − mean over the valid directions (so Σ_j c_j = 0)."""
    torch.manual_seed(0)
    cfg = AKCRConfig(width=D, hidden=H, confidence=4, heads=2, max_tokens=6)
    model = AKCRModel(cfg, _inputs()).eval()
    rng = np.random.default_rng(3)
    x = model.featurise([_obs(rng) for _ in range(3)])
    h = torch.randn(3, H)
    i_obj, i_room = torch.randn(3, D), torch.randn(3, D)
    with torch.no_grad():
        _, _, conf, enriched, extras = model.knowledge(x, h, i_obj, i_room, model.external_features())
        nothing = x.classes.clone().fill_(-1)  # a state that sees no class: nothing to enrich with
        x.classes = nothing
        _, _, _, kept, _ = model.knowledge(x, h, i_obj, i_room, model.external_features())
    assert torch.allclose(kept, i_obj)  # the residual: no sub-graph, the query unchanged
    assert not torch.allclose(enriched, i_obj)
    c = conf[..., 0]
    assert torch.allclose((c * x.valid).sum(-1), torch.zeros(3), atol=1e-5)
    assert (extras["enrichment_entropy"] <= 1 + 1e-6).all() and (extras["confidence_spread"] >= 0).all()


def test_the_memory_carries_history() -> None:
    """h_t = f(m_0..m_t): a different first observation changes a later decision's hidden state."""
    torch.manual_seed(0)
    cfg = AKCRConfig(variant="AK", width=D, hidden=H, confidence=4, heads=2, max_tokens=6)
    model = AKCRModel(cfg, _inputs()).eval()
    rng = np.random.default_rng(2)
    a, b, later = _obs(rng), _obs(rng), _obs(rng)
    words = model.encode_instructions([np.ones((3, 10), np.float32)])

    def run(first: dict[str, np.ndarray]) -> torch.Tensor:
        memory, h = Memory(), model.initial_state(1)
        ext = model.external_features()
        h = model.step(model.featurise([first]), words, h, memory, ext)["h"]
        return model.step(model.featurise([later]), words, h, memory, ext)["h"]

    with torch.no_grad():
        assert torch.allclose(run(a), run(a))
        assert not torch.allclose(run(a), run(b))


def test_the_target_evidence_finds_the_direction_that_sees_the_instructions_object() -> None:
    """e_j: 1 where a label's text feature is one of the words' (less with the object's distance), the phrase
    score sharpening with eq. 2's attention."""
    torch.manual_seed(0)
    cfg = AKCRConfig(width=D, hidden=H, confidence=4, heads=2, max_tokens=6)
    inputs = _inputs()
    model = AKCRModel(cfg, inputs).eval()
    rng = np.random.default_rng(4)
    obs = _obs(rng, degree=4)
    obs["neighbours"][:3] = [5, 6, 7]
    obs["neighbour_labels"][:3] = [[2, 0, -1], [0, 1, -1], [-1, -1, -1]]  # label 2 seen only to the first
    obs["neighbour_label_distances"][0, 0] = 2.0  # its object 2 m from there
    obs["labels"][:] = [1, -1, -1]
    obs["visited"][:] = 0
    obs["visited"][6] = 1
    words = rng.normal(size=(3, 10)).astype(np.float32)
    words[1] = 3.0 * inputs.label_features[2]  # the instruction's object word is label 2's name
    x = model.featurise([obs])
    unit = model.encode_instructions([words])[2]
    with torch.no_grad():
        uniform = model.target_evidence(x, unit, torch.zeros(1, 3))[0]
        on_object = model.target_evidence(x, unit, torch.tensor([[-9.0, 9.0, -9.0]]))[0]
    assert uniform[0, 2] == pytest.approx(1.0, abs=1e-5) and (uniform[1:, 2] < 0.99).all()
    assert uniform[0, 3] == pytest.approx(np.exp(-1.0), abs=1e-5)  # nearness: exp(-2 m / the 2 m radius)
    assert on_object[0, 0] == pytest.approx(1.0, abs=1e-3) and uniform[0, 0] < on_object[0, 0]
    assert (uniform[2] == 0).all()  # a direction that sees nothing
    assert x.geometry[0, :3, GEOMETRY].tolist() == [0.0, 1.0, 0.0] and x.geometry[0, -1, GEOMETRY] == 1.0


def test_visits_tell_a_return_from_a_first_arrival() -> None:
    """The policy's own walk: arrivals per neighbour, earlier arrivals here, the way back; a stay is no arrival."""
    from kgnav.systems.akcr.inputs import Visits

    def obs(node: int, *nbrs: int) -> dict[str, object]:
        return {"node": node, "neighbours": np.array([*nbrs, -1, -1])}

    visits = Visits()
    first = visits.see(0, obs(1, 2, 3))
    assert first["here_before"] == 0 and first["came_from"] == -1 and first["arrivals"].tolist() == [0, 0, 0, 0]
    visits.see(0, obs(2, 1, 4))  # 1 -> 2
    assert visits.see(0, obs(2, 1, 4))["here_before"] == 0  # a stay at 2 is not a second arrival
    back = visits.see(0, obs(1, 2, 3))  # 2 -> 1: a return
    assert back["here_before"] == 1 and back["came_from"] == 2 and back["arrivals"].tolist() == [1, 0, 0, 0]
    assert visits.see(1, obs(1, 2, 3))["here_before"] == 0  # rows keep their own walks
    visits.reset(0)
    assert visits.see(0, obs(1, 2, 3))["here_before"] == 0
