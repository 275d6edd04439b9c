"""Scoring throughput: kgnav's batched scorer vs a straightforward networkx-based scorer.

Workload: 5 random walks per R2R train instruction (about 70k trajectories on the 61 train scans).
Each walk starts at the instruction's start and takes len(path) - 1 + U{-2..4} random steps to
neighbours. Both scorers compute NE, SR, OSR, TL, SPL, nDTW, SDTW and CLS (and must agree).

In-process: median seconds (``--repeats``, both scorers) to score the loaded trajectories (graph building
and all-pairs distances included for both), and peak traced memory. Whole-process: ``kgnav eval --json``
vs ``python benchmarks/_nx_scorer.py`` on the same files, and the same ``kgnav eval`` called through
``kgnav.cli.main`` with the interpreter's clean-up kept (what leaving at once saves), run alternately
``--repeats`` times (median wall time, peak RSS of the child).

Run: ``python benchmarks/bench_scoring.py [--walks 5] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _nx_scorer
import numpy as np
from _common import measure, require_data, table

from kgnav.datasets.vln import load_annotations
from kgnav.eval.scoring import Scorer, summarize
from kgnav.graph import MatterportScans, NavGraph


def make_workload(conn: Path, ann_path: Path, walks: int, seed: int, out: Path) -> tuple[Path, Path]:
    scans = MatterportScans(conn)
    records = json.loads(ann_path.read_text())
    rng = np.random.default_rng(seed)
    new_records, preds = [], []
    for rec in records:
        g = scans[rec["scan"]]
        for w in range(walks):
            copy = dict(rec, path_id=rec["path_id"] * 100 + w)
            new_records.append(copy)
            for k in range(len(rec["instructions"])):
                node = g.index(rec["path"][0])
                walk = [node]
                for _ in range(max(0, len(rec["path"]) - 1 + int(rng.integers(-2, 5)))):
                    walk.append(int(rng.choice(g.neighbor_indices(walk[-1]))))
                traj = [[g.ids[i], 0.0, 0.0] for i in walk]
                preds.append({"instr_id": f"{copy['path_id']}_{k}", "trajectory": traj})
    ann_out, pred_out = out / "annotations.json", out / "predictions.json"
    ann_out.write_text(json.dumps(new_records))
    pred_out.write_text(json.dumps(preds))
    return ann_out, pred_out


PEAK = (
    "import atexit, os, re, runpy, sys\n"
    "def peak():\n"
    "    text = open('/proc/self/status').read()\n"
    "    sys.stderr.write('VmHWM ' + re.search(r'VmHWM:\\s+(\\d+)', text).group(1) + '\\n')\n"
    "atexit.register(peak)\n"
    "_exit = os._exit\n"
    "def leave(code):\n"  # kgnav eval leaves without the interpreter's clean-up (kgnav.cli.finish)
    "    peak()\n"
    "    _exit(code)\n"
    "os._exit = leave\n"
    "sys.argv = sys.argv[1:]\n"
    "if sys.argv[0] == 'kgnav.cli:main':\n"
    "    from kgnav.cli import main\n"
    "    sys.exit(main(sys.argv[1:]))\n"
    "runpy.run_path(sys.argv[0], run_name='__main__') if sys.argv[0].endswith('.py') "
    "else runpy.run_module(sys.argv[0], run_name='__main__')\n"
)
"""Runs ``python -c PEAK target args...``: a script, a module, or ``kgnav.cli:main`` (called as a function)."""


def child_run(cmd: list[str]) -> tuple[float, float, str]:
    """Wall seconds, the child's own peak RSS (MiB, VmHWM read as it exits), and its stdout."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PEAK, *cmd], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    found = re.search(r"VmHWM (\d+)", proc.stderr)
    if proc.returncode or not found:
        raise SystemExit(f"{cmd[:2]} failed: {proc.stderr[-500:]}")
    return wall, int(found.group(1)) / 1024, proc.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--walks", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    conn = require_data("mp3d_connectivity")
    r2r = require_data("vln_annotations") / "R2R_train.json"
    with tempfile.TemporaryDirectory() as tmp:
        ann_path, pred_path = make_workload(conn, r2r, args.walks, args.seed, Path(tmp))
        episodes = {e.instr_id: e for e in load_annotations(ann_path)}
        preds = json.loads(pred_path.read_text())
        eps = [episodes[p["instr_id"]] for p in preds]
        trajs = [tuple(s[0] for s in p["trajectory"]) for p in preds]
        items = [(e.scan, list(t), list(e.path)) for e, t in zip(eps, trajs, strict=True)]
        print(f"{len(trajs)} trajectories on {len({e.scan for e in eps})} scans")

        scan_ids = {e.scan for e in eps}
        nx_graphs = _nx_scorer.load_graphs(conn, scan_ids)

        def kgnav_graphs() -> dict[str, NavGraph]:
            scans = MatterportScans(conn)
            return {s: scans[s] for s in scan_ids}

        graphs = kgnav_graphs()

        def run_kgnav(loaded: dict[str, NavGraph]) -> dict[str, float]:
            fresh = {s: NavGraph(g.ids, g.pos, g.indptr, g.indices, g.weights, name=s) for s, g in loaded.items()}
            return summarize(Scorer(fresh).score(eps, trajs), "r2r")  # fresh graphs: no cached distances

        nx_t, nx_mem, nx_res = measure(lambda: _nx_scorer.score(nx_graphs, items), args.repeats)
        kg_t, kg_mem, kg_res = measure(lambda: run_kgnav(graphs), args.repeats)
        nx_load, _, _ = measure(lambda: _nx_scorer.load_graphs(conn, scan_ids), 1)
        kg_load, _, _ = measure(kgnav_graphs, args.repeats)
        for key, value in nx_res.items():
            assert abs(kg_res[key] - value) < 1e-9, (key, kg_res[key], value)
        print("\nIn-process: scoring with graphs loaded (all-pairs distances included), then with loading:")
        rows = [
            ["networkx scorer", nx_t, 1.0, nx_mem, nx_t + nx_load, 1.0],
            ["kgnav Scorer", kg_t, nx_t / kg_t, kg_mem, kg_t + kg_load, (nx_t + nx_load) / (kg_t + kg_load)],
        ]
        print(table(["scorer", "median s", "speed-up", "peak MiB (tracemalloc)", "+ load s", "speed-up"], rows))

        kg_cmd = [
            "kgnav.cli",
            "eval",
            "--connectivity",
            str(conn),
            "--annotations",
            str(ann_path),
            "--predictions",
            str(pred_path),
            "--json",
        ]
        nx_cmd = [str(Path(__file__).with_name("_nx_scorer.py")), str(conn), str(ann_path), str(pred_path)]
        kept = ["kgnav.cli:main", *kg_cmd[1:]]
        commands = {"nx": nx_cmd, "kg": kg_cmd, "kept": kept}
        runs: dict[str, list[tuple[float, float, str]]] = {k: [] for k in commands}
        for _ in range(args.repeats):  # alternating, so a slow spell of the machine meets all three
            for key, cmd in commands.items():
                runs[key].append(child_run(cmd))
        wall = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
        rss = {k: max(r[1] for r in v) for k, v in runs.items()}
        out = runs["kg"][-1][2]
        assert runs["kept"][-1][2] == out
        print(f"\nWhole process (parse JSON, load graphs, score, print; median of {args.repeats}, alternating):")
        rows = [
            ["python _nx_scorer.py", wall["nx"], 1.0, rss["nx"]],
            ["kgnav eval --json", wall["kg"], wall["nx"] / wall["kg"], rss["kg"]],
            [
                "  the same through main(), interpreter clean-up kept",
                wall["kept"],
                wall["nx"] / wall["kept"],
                rss["kept"],
            ],
        ]
        print(table(["command", "wall s", "speed-up", "peak RSS MiB"], rows))
        print(f"\nkgnav eval: {out}")


if __name__ == "__main__":
    main()
