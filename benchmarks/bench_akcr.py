"""AKCR-AH's knowledge step and external GCN against their speed targets (issue: AKCR-AH, Sec. 2).

- One whole knowledge step (sub-graph gather of the classes seen from here and the neighbours, fusion with
  the external graph, the internal GCN, the class-node and object attentions, room reasoning) for one agent
  and a batch of 100, on ASKNAV observations of procedural houses: targets ≤ 2 ms and ≤ 20 ms. The
  external GCN's layers are computed once per batch forward (they do not depend on the step) and timed
  apart.
- The external GCN (K = 2 over the ~2,700-node ConceptNet graph, D_w = 300) against the same two layers
  written directly as pre-normalised ``torch.sparse_csr`` products: target ≤ 1.5×; PyG's ``GCNConv`` on
  ``edge_index`` (normalising on every call) beside them for scale.

Medians of repeated runs, no gradient (inference) and with gradient (training), torch's threads = the
machine's cores. Run: ``python benchmarks/bench_akcr.py``
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch
from _common import require_data, table

from kgnav.envs import make
from kgnav.systems.akcr.model import AKCRConfig, AKCRModel
from kgnav.systems.akcr.policy import knowledge_inputs


def median_ms(fn: Callable[[], object], repeats: int = 30) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    require_data("knowledge/vg1600_bottomup")
    torch.manual_seed(0)
    env = make("asknav", split="val_unseen", episodes=100, actions="local")
    obs = [env.reset(seed=i, options={"episode": i})[0] for i in range(100)]
    vocab = env.vocabulary
    inputs, report = knowledge_inputs(vocab.labels, vocab.rooms, scenes=[env.tasks.house(h) for h in range(10)])
    model = AKCRModel(AKCRConfig(variant="AK"), inputs)
    cfg = model.config
    rows = []
    with torch.no_grad():
        external = model.external_features()
    for batch in (1, 100):
        x = model.featurise(obs[:batch])
        h = torch.randn(batch, cfg.hidden)
        i_obj, i_room = torch.randn(batch, cfg.width), torch.randn(batch, cfg.width)
        target = 2.0 if batch == 1 else 20.0

        def step(
            x: object = x, h: torch.Tensor = h, i_obj: torch.Tensor = i_obj, i_room: torch.Tensor = i_room
        ) -> object:
            return model.knowledge(x, h, i_obj, i_room, external)  # type: ignore[arg-type]

        with torch.no_grad():
            infer = median_ms(step)
        ext = [e.detach().requires_grad_() for e in external]

        def train_step(
            x: object = x,
            h: torch.Tensor = h,
            i_obj: torch.Tensor = i_obj,
            i_room: torch.Tensor = i_room,
            ext: list[torch.Tensor] = ext,
        ) -> None:
            f_o, f_dir, conf, i2, _ = model.knowledge(x, h, i_obj, i_room, ext)  # type: ignore[arg-type]
            (f_o.sum() + f_dir.sum() + conf.sum() + i2.sum()).backward()

        train = median_ms(train_step, 10)
        featurise = median_ms(lambda batch=batch: model.featurise(obs[:batch]))
        rows.append(
            (f"knowledge step, batch {batch}", infer, train, featurise, target, "yes" if infer <= target else "NO")
        )
    print(
        f"{len(inputs.labels)} labels ({len(report['unmapped_labels'])} unmapped), {report['classes']} classes, "
        f"{report['external_nodes']} external nodes, {report['external_nnz']} non-zeros; sampled classes per "
        f"agent: {tuple(model.featurise(obs).classes.shape)} (batch, max)"
    )
    print(table(("what", "no-grad ms", "fwd+bwd ms", "featurise ms", "target ms", "within"), rows))

    gcn = model.external
    adjacency, features = gcn.adjacency, gcn.project(gcn.features).detach()
    weights = [layer.weight.detach().T.contiguous() for layer in gcn.layers]

    def reference() -> torch.Tensor:
        y = features
        for w in weights:
            y = torch.relu(adjacency @ (y @ w))  # pre-normalised sparse_csr products, nothing else
        return y

    with torch.no_grad():
        ours = median_ms(lambda: gcn.propagate(features))
        whole = median_ms(gcn)
        ref = median_ms(reference)
    lines = [
        ("external GCN: K = 2 layers (ours)", ours, ours / ref),
        ("two sparse_csr layers (reference)", ref, 1.0),
        ("ours + the 256 -> 300 input projection", whole, whole / ref),
    ]
    try:
        from torch_geometric.nn import GCNConv

        coo = adjacency.to_sparse_coo().coalesce()
        edge_index, edge_weight = coo.indices(), coo.values()
        convs = [GCNConv(cfg.width, cfg.width, bias=False, normalize=True) for _ in weights]

        def pyg() -> torch.Tensor:
            y = features
            for conv in convs:
                y = torch.relu(conv(y, edge_index, edge_weight))
            return y

        with torch.no_grad():
            t = median_ms(pyg, 10)
        lines.append(("PyG GCNConv x2 on edge_index", t, t / ref))
    except ImportError:
        lines.append(("PyG GCNConv (torch-geometric not installed)", float("nan"), float("nan")))
    print(table(("external GCN, no grad", "ms", "x reference"), lines))
    print(f"target: ours <= 1.5x the reference -> {'yes' if ours <= 1.5 * ref else 'NO'} ({ours / ref:.2f}x)")


if __name__ == "__main__":
    main()
