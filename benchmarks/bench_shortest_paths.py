"""All-pairs shortest paths with predecessors over the 90 Matterport3D scans.

Compares, side by side in one run: kgnav's ``NavGraph.all_pairs`` (scipy.sparse.csgraph Dijkstra from
every source, and Floyd-Warshall), and networkx ``all_pairs_dijkstra`` (lengths and paths, the usual
way VLN code gets both). Prints median seconds over repeats, the ratio to networkx, and peak traced
memory (tracemalloc) of one run.

Run: ``python benchmarks/bench_shortest_paths.py [--repeats 5]``
"""

from __future__ import annotations

import argparse

import networkx as nx
from _common import measure, require_data, table

from kgnav.graph import MatterportScans, NavGraph
from kgnav.graph.convert import to_networkx


def kgnav_all_pairs(graphs: list[NavGraph], method: str) -> list[object]:
    """Distances and predecessors of every scan, kept (as a planner would keep them)."""
    fresh = [NavGraph(g.ids, g.pos, g.indptr, g.indices, g.weights) for g in graphs]  # nothing cached
    return [g.all_pairs(method) for g in fresh]  # type: ignore[arg-type]


def networkx_all_pairs(graphs: list[nx.Graph]) -> list[object]:
    """Lengths and paths of every scan from networkx, kept."""
    return [dict(nx.all_pairs_dijkstra(g)) for g in graphs]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    scans = MatterportScans(require_data("mp3d_connectivity"))
    graphs = [scans[s] for s in scans]
    nx_graphs = [to_networkx(g) for g in graphs]
    print(f"{len(graphs)} scans, {sum(g.num_nodes for g in graphs)} nodes, {sum(g.num_edges for g in graphs)} edges")
    results = {
        "networkx all_pairs_dijkstra": measure(lambda: networkx_all_pairs(nx_graphs), max(1, args.repeats // 2)),
        "kgnav all_pairs (auto: FW <= 400 nodes)": measure(lambda: kgnav_all_pairs(graphs, "auto"), args.repeats),
        "kgnav all_pairs (Dijkstra)": measure(lambda: kgnav_all_pairs(graphs, "D"), args.repeats),
        "kgnav all_pairs (Floyd-Warshall)": measure(lambda: kgnav_all_pairs(graphs, "FW"), args.repeats),
    }
    base = results["networkx all_pairs_dijkstra"][0]
    rows = [[name, t, base / t, mem] for name, (t, mem, _) in results.items()]
    print(table(["method (distances + predecessors)", "median s", "speed-up vs networkx", "peak MiB"], rows))


if __name__ == "__main__":
    main()
