"""AZHP speed: batched SZP + GZS forward, dense padded vs PyG sparse (training throughput: bench_training.py).

The forward pass takes 64 graphs x 100 nodes at D_h = 256.

The dense path is kgnav's (``kgnav.systems.azhp.szp.SceneZonePartition`` + ``GoalZoneSelection`` on padded
``(B, N, D)`` tensors). The sparse path computes the same equations on a PyG ``Batch`` edge list (edges
where e_ij < THR_d, ``torch_geometric.utils.softmax`` per row, scatter sums); it is written here only to
be measured against. Graphs have 60-100 nodes at random positions in a 30 m square.

Run: ``python benchmarks/bench_azhp.py [--repeats 20] [--threads 1]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from _common import table

from kgnav.systems.azhp.gzs import GoalZoneSelection
from kgnav.systems.azhp.szp import SceneZonePartition


def graphs(b: int, n_max: int, d: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[int]]:
    g = torch.Generator().manual_seed(seed)
    sizes = torch.randint(60, n_max + 1, (b,), generator=g).tolist()
    h = torch.randn(b, n_max, d, generator=g)
    xy = torch.rand(b, n_max, 2, generator=g) * 30
    mask = torch.arange(n_max)[None] < torch.tensor(sizes)[:, None]
    return h, torch.cdist(xy, xy), mask, sizes


def dense_forward(
    szp: SceneZonePartition,
    gzs: GoalZoneSelection,
    h: torch.Tensor,
    dist: torch.Tensor,
    mask: torch.Tensor,
    sentence: torch.Tensor,
    n_zones: torch.Tensor,
) -> torch.Tensor:
    part = szp(h, dist, mask, n_zones)
    zones = torch.gather(part.zones, 1, part.centres.clamp(min=0)[..., None].expand(-1, -1, h.shape[-1]))
    return gzs(sentence, zones, part.centres >= 0)


def to_pyg(h: torch.Tensor, dist: torch.Tensor, sizes: list[int], thr: float) -> object:
    from torch_geometric.data import Batch, Data

    items = []
    for b, n in enumerate(sizes):
        near = (dist[b, :n, :n] < thr) | torch.eye(n, dtype=torch.bool)
        items.append(Data(x=h[b, :n], edge_index=near.nonzero().T.contiguous(), num_nodes=n))
    return Batch.from_data_list(items)


def sparse_forward(
    szp: SceneZonePartition, gzs: GoalZoneSelection, batch: object, sentence: torch.Tensor, k: int
) -> torch.Tensor:
    from torch_geometric.utils import softmax, to_dense_batch

    x, (src, dst), graph = batch.x, batch.edge_index, batch.batch  # type: ignore[attr-defined]
    d = x.shape[-1]
    left = szp.w_h(x) @ szp.w_s.weight[0, :d]
    right = x @ szp.w_s.weight[0, d:]
    s = szp.act(left[src] + right[dst])  # eq. 6 on edges i -> j
    a = softmax(s, src, num_nodes=x.shape[0])
    z = torch.zeros_like(x).index_add_(0, src, a[:, None] * x[dst])
    a2, a3 = szp.w_2(z).squeeze(-1), szp.w_3(z).squeeze(-1)
    diff = torch.zeros(x.shape[0]).index_add_(0, src, a2[src] - a3[dst])  # eq. 7 sum over neighbours
    phi = torch.sigmoid(szp.w_1(z).squeeze(-1) + diff)
    dense_phi, _ = to_dense_batch(phi, graph, fill_value=float("-inf"))
    dense_z, _ = to_dense_batch(z, graph)
    top = dense_phi.topk(k, dim=1).indices
    zones = torch.gather(dense_z, 1, top[..., None].expand(-1, -1, d))
    return gzs(sentence, zones, torch.ones_like(top, dtype=torch.bool))


def median_ms(fn: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def forward_table(repeats: int, threads: int) -> None:
    torch.set_num_threads(threads)
    b, n, d, k = 64, 100, 256, 30  # N_z = ⌈100 · 0.3⌉
    torch.manual_seed(0)
    szp, gzs = SceneZonePartition(d), GoalZoneSelection(d)
    h, dist, mask, sizes = graphs(b, n, d)
    sentence = torch.randn(b, d)
    nz = torch.full((b,), k)
    rows = []
    with torch.no_grad():
        dense_forward(szp, gzs, h, dist, mask, sentence, nz)
        dense = median_ms(lambda: dense_forward(szp, gzs, h, dist, mask, sentence, nz), repeats)
        rows.append(["dense padded (kgnav)", f"{dense:.1f}", "1.00"])
        build = median_ms(lambda: to_pyg(h, dist, sizes, szp.thr_d), max(3, repeats // 4))
        batch = to_pyg(h, dist, sizes, szp.thr_d)
        sparse = median_ms(lambda: sparse_forward(szp, gzs, batch, sentence, k), repeats)
        rows.append(["PyG Batch, edge list", f"{sparse:.1f}", f"{sparse / dense:.2f}"])
        rows.append(["PyG Batch, + building the Batch", f"{sparse + build:.1f}", f"{(sparse + build) / dense:.2f}"])
    with torch.enable_grad():
        h.requires_grad_(True)
        grad = median_ms(
            lambda: dense_forward(szp, gzs, h, dist, mask, sentence, nz).nan_to_num(0, 0, 0).sum().backward(),
            max(3, repeats // 2),
        )
    rows.append(["dense padded, forward + backward", f"{grad:.1f}", f"{grad / dense:.2f}"])
    print(f"## SZP + GZS forward: {b} graphs x 60-{n} nodes, D_h = {d}, N_z = {k}, {threads} thread(s)\n")
    print(table(["path", "median ms", "x dense"], rows))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    forward_table(args.repeats, args.threads)


if __name__ == "__main__":
    main()
