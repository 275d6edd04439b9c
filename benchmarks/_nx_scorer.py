"""A straightforward networkx-based VLN scorer, the baseline of ``bench_scoring.py``.

Written the way evaluation scripts in VLN codebases usually are: build an ``nx.Graph`` per scan from
the connectivity JSON, take ``dict(nx.all_pairs_dijkstra_path_length(G))``, then loop over trajectories
in Python for NE, SR, OSR, TL, SPL, nDTW, SDTW and CLS.

Run as a script for the whole-process comparison:
``python benchmarks/_nx_scorer.py CONNECTIVITY_DIR ANNOTATIONS PREDICTIONS``
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np


def load_graph(path: Path) -> nx.Graph:
    data = json.loads(path.read_text())
    g = nx.Graph()
    for item in data:
        if not item["included"]:
            continue
        for j, conn in enumerate(item["unobstructed"]):
            if conn and data[j]["included"]:
                p, q = item["pose"], data[j]["pose"]
                d = math.dist((p[3], p[7], p[11]), (q[3], q[7], q[11]))
                g.add_edge(item["image_id"], data[j]["image_id"], weight=d)
    return g


def dtw(dist: dict[str, dict[str, float]], pred: list[str], ref: list[str]) -> float:
    table = np.inf * np.ones((len(pred) + 1, len(ref) + 1))
    table[0][0] = 0
    for i in range(1, len(pred) + 1):
        for j in range(1, len(ref) + 1):
            best = min(table[i - 1][j], table[i][j - 1], table[i - 1][j - 1])
            table[i][j] = dist[pred[i - 1]][ref[j - 1]] + best
    return float(table[len(pred)][len(ref)])


def score_one(dist: dict[str, dict[str, float]], graph: nx.Graph, pred: list[str], ref: list[str]) -> dict[str, float]:
    goal = ref[-1]
    for a, b in zip(pred[:-1], pred[1:]):
        if a != b and not graph.has_edge(a, b):
            raise ValueError(f"non-adjacent step {a} -> {b}")
    ne = dist[pred[-1]][goal]
    tl = sum(dist[a][b] for a, b in zip(pred[:-1], pred[1:]))
    shortest = dist[ref[0]][goal]
    sr = float(ne < 3.0)
    osr = float(min(dist[v][goal] for v in pred) < 3.0)
    spl = sr * shortest / max(tl, shortest) if max(tl, shortest) > 0 else sr
    ndtw = math.exp(-dtw(dist, pred, ref) / (3.0 * len(ref)))
    coverage = float(np.mean([math.exp(-min(dist[u][v] for v in pred) / 3.0) for u in ref]))
    ref_len = sum(dist[a][b] for a, b in zip(ref[:-1], ref[1:]))
    expected = coverage * ref_len
    denom = expected + abs(expected - tl)
    cls = coverage * (expected / denom if denom > 0 else 1.0)
    return {"sr": sr, "osr": osr, "spl": spl, "ne": ne, "tl": tl, "ndtw": ndtw, "sdtw": sr * ndtw, "cls": cls}


def load_graphs(conn_dir: Path, scans: set[str]) -> dict[str, nx.Graph]:
    return {scan: load_graph(conn_dir / f"{scan}_connectivity.json") for scan in sorted(scans)}


def score(graphs: dict[str, nx.Graph], items: list[tuple[str, list[str], list[str]]]) -> dict[str, float]:
    """Mean metrics over ``(scan, trajectory, reference path)`` items (all-pairs distances included)."""
    dists: dict[str, Any] = {}
    rows = []
    for scan, pred, ref in items:
        if scan not in dists:
            dists[scan] = dict(nx.all_pairs_dijkstra_path_length(graphs[scan]))
        rows.append(score_one(dists[scan], graphs[scan], pred, ref))
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def main() -> None:
    conn_dir, ann_path, pred_path = (Path(a) for a in sys.argv[1:4])
    gt = {}
    for rec in json.loads(ann_path.read_text()):
        for k in range(len(rec["instructions"])):
            gt[f"{rec['path_id']}_{k}"] = rec
    preds = json.loads(pred_path.read_text())
    items = [(gt[p["instr_id"]]["scan"], [s[0] for s in p["trajectory"]], gt[p["instr_id"]]["path"]) for p in preds]
    print(json.dumps(score(load_graphs(conn_dir, {i[0] for i in items}), items)))


if __name__ == "__main__":
    main()
