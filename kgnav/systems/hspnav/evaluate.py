"""HSPNav's Tables I-II on unseen houses: the test set, one method's records, and the tables of a results folder.

The test set (:func:`heldout_spec`) is ``episodes`` objectnav episodes (687 by default: the size of HSPNav's
test set, Sec. IV-A) in houses of seed :data:`TEST_SEED`, which no training seed reaches, with goal
categories in the paper's proportions (:func:`~kgnav.envs.objectnav.goal_mix`: 340 of the 687 ask for a
table). Episode ``i`` runs with reset seed ``seed + i`` through :func:`kgnav.eval.runner.run`, so every
method meets the same starts, goals and segmentation noise. ``split="val"`` runs the same way in the houses
of :data:`VALIDATION_SEED`, for choosing a training setup without looking at the test houses.

Methods (:data:`METHODS`): ``random`` (uniform sub-goals with HSPNav's perception and stop check: the ε = 1
policy), ``frontier`` and ``knowledge`` (the map-building frontier explorer, plain and led by the knowledge
store's room priors, in Habitat's discrete actions), ``no-gsp`` and ``full`` (a ``kgnav train hspnav``
run, greedy). ``gt=True`` gives every method the true labels at confidence 1 — HSPNav's "+GT", which
"replace[s] ACNet's predictions using ground-truth semantic segmentation" at test time (Table II's
caption; our reading: the same trained network, evaluated on true labels).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from kgnav.envs.objectnav import OBJECTNAV_MAX_STEPS
from kgnav.errors import ConfigError
from kgnav.eval.runner import RunSpec, run

__all__ = [
    "METHODS",
    "SPLITS",
    "TEST_EPISODES",
    "TEST_SEED",
    "VALIDATION_SEED",
    "evaluate_method",
    "heldout_spec",
    "results_tables",
    "summarise",
    "write_records",
]

TEST_SEED = 1000
"""Seed of the test houses (training runs use their own seed's houses: 0, 1, 2, ...)."""
VALIDATION_SEED = 900
"""Seed of the validation houses: for choosing a training setup, so that the test houses never are."""
SPLITS = {"test": TEST_SEED, "val": VALIDATION_SEED}
"""The held-out splits by name."""
TEST_EPISODES = 687
"""HSPNav Sec. IV-A: "687 test VSN episodes"."""
METHODS = ("random", "frontier", "knowledge", "no-gsp", "full")
"""Table I's rows, in order."""


def heldout_spec(
    method: str,
    episodes: int = TEST_EPISODES,
    *,
    gt: bool = False,
    checkpoint: str | Path | None = None,
    map_size: int = 64,
    seed: int = 0,
    device: str = "cpu",
    max_steps: int = OBJECTNAV_MAX_STEPS,
    split: str = "test",
    recover: bool = False,
) -> RunSpec:
    """The run of ``method`` on the test set (``split="val"``: the validation houses, same goal mix).

    ``recover``: the learned methods skip directions that just got nowhere
    (:class:`~kgnav.systems.hspnav.perception.BlockedDirections`).

    ``checkpoint`` is the trained run: the learned methods' network, and the random baseline's perception
    (which needs the run's 40 map categories).
    """
    from kgnav.envs.segmentation import SegmentationNoise

    if method not in METHODS:
        raise ConfigError("method", method, fix=f"one of {', '.join(METHODS)}")
    if split not in SPLITS:
        raise ConfigError("split", split, fix=f"one of {', '.join(SPLITS)}")
    env: dict[str, Any] = {
        "seed": SPLITS[split],
        "episodes": episodes,
        "goals": "paper",
        "max_steps": max_steps,
        "noise": None if gt else SegmentationNoise(),
    }
    if method in ("frontier", "knowledge"):
        return RunSpec("objectnav", method, env_kwargs=env, seed=seed)
    if checkpoint is None:
        raise ConfigError("checkpoint", None, fix=f"a `kgnav train hspnav` run folder for {method!r}")
    env.update(actions="subgoal", local_map=map_size)
    kwargs: dict[str, Any] = {
        "checkpoint": str(checkpoint),
        "device": device,
        "policy": "random" if method == "random" else "greedy",
    }
    if recover and method != "random":
        kwargs["recover"] = True
    return RunSpec("objectnav", "hspnav", env_kwargs=env, planner_kwargs=kwargs, seed=seed)


def evaluate_method(
    method: str,
    episodes: int = TEST_EPISODES,
    *,
    gt: bool = False,
    checkpoint: str | Path | None = None,
    map_size: int = 64,
    seed: int = 0,
    workers: int = 1,
    device: str = "cpu",
    quiet: bool = False,
    max_steps: int = OBJECTNAV_MAX_STEPS,
    indices: Sequence[int] | None = None,
    split: str = "test",
    recover: bool = False,
) -> list[dict[str, Any]]:
    """One record per test episode: its goal category, SR, SPL, steps, path length, final distance.

    ``episodes`` is the size of the test set; ``indices`` runs only those of its episodes (each exactly as
    in a whole run: episode ``i`` always has reset seed ``seed + i``), so a long evaluation can be split.
    """
    spec = heldout_spec(
        method,
        episodes,
        gt=gt,
        checkpoint=checkpoint,
        map_size=map_size,
        seed=seed,
        device=device,
        max_steps=max_steps,
        split=split,
        recover=recover,
    )
    chosen = list(range(episodes)) if indices is None else [int(i) for i in indices]
    outside = [i for i in chosen if not 0 <= i < episodes]
    if outside:
        raise ConfigError("indices", outside[:3], fix=f"episode indices in 0 .. {episodes - 1} (`episodes` is the set)")
    result = run(spec, episodes=chosen, workers=workers, quiet=quiet)
    out = []
    for rec in result.records.to_dict("records"):
        row = {k: float(v) for k, v in rec.items() if isinstance(v, int | float) and not isinstance(v, bool)}
        out.append(
            {**row, "episode": int(rec["episode"]), "goal": str(rec["target"]), "instr_id": str(rec["instr_id"])}
        )
    return out


def summarise(records: Sequence[dict[str, Any]], max_steps: int = OBJECTNAV_MAX_STEPS) -> dict[str, Any]:
    """SR (%) and SPL over the records, and per goal category.

    Where the records carry them, also the mean final distance ``ne`` (m, finite ones), path length ``tl``
    (m), OSR (%) and ``ended``: the % of episodes that stopped before ``max_steps``.
    """

    def block(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
        out = {
            "sr": 100 * float(np.mean([r["sr"] for r in rows])),
            "spl": float(np.mean([r["spl"] for r in rows])),
            "episodes": float(len(rows)),
        }
        for key in ("ne", "tl"):
            values = [float(r[key]) for r in rows if r.get(key) is not None and math.isfinite(float(r[key]))]
            if values:
                out[key] = float(np.mean(values))
        if all("osr" in r for r in rows):
            out["osr"] = 100 * float(np.mean([r["osr"] for r in rows]))
        if all("steps" in r for r in rows):
            out["ended"] = 100 * float(np.mean([r["steps"] < max_steps for r in rows]))
        return out

    if not records:
        raise ConfigError("records", 0, fix="evaluate at least one episode")
    goals = sorted({str(r["goal"]) for r in records})
    return {"all": block(records), **{g: block([r for r in records if r["goal"] == g]) for g in goals}}


def _mean_std(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{np.mean(values):.1f} ± {np.std(values, ddof=1):.1f}"


def results_tables(folder: str | Path, results: str = "results") -> str:
    """Tables I and II from ``folder/<results>/<method>[_gt]_s<seed>.json`` (``experiments/hspnav/tables.py``).

    Mean ± standard deviation over the seeds found; SR in %, SPL x 100.
    """
    from kgnav.goals import GOALS

    files = sorted(Path(folder, results).glob("*.json"))
    if not files:
        raise ConfigError("results", str(Path(folder, results)), fix="run experiments/hspnav/tables.py first")
    runs: dict[str, list[dict[str, Any]]] = {}
    for f in files:
        name = f.stem.rsplit("_s", 1)[0]
        runs.setdefault(name, []).append(summarise(json.loads(f.read_text())["records"]))
    episodes = {int(s["all"]["episodes"]) for rows in runs.values() for s in rows}
    lines = [
        f"Table I (unseen houses, {'/'.join(map(str, sorted(episodes)))} episodes, noisy semantics; +GT: "
        "true labels; mean ± sd over seeds; SPL x 100; NE, TL in m; ended: % stopped before the step limit)",
        f"{'method':<12}{'seeds':>6}{'SR %':>14}{'SPL':>14}"
        + "".join(f"{h:>9}" for h in ("NE", "TL", "OSR %", "ended %")),
    ]
    for m in (*METHODS, "no-gsp_gt", "full_gt"):
        rows = runs.get(m, [])
        if rows:
            sr = _mean_std([r["all"]["sr"] for r in rows])
            spl = _mean_std([100 * r["all"]["spl"] for r in rows])
            extra = [
                f"{np.mean(got):.1f}" if (got := [r["all"][k] for r in rows if k in r["all"]]) else "-"
                for k in ("ne", "tl", "osr", "ended")
            ]
            lines.append(
                f"{m.replace('_gt', ' +GT'):<12}{len(rows):>6}{sr:>14}{spl:>14}" + "".join(f"{x:>9}" for x in extra)
            )
    lines += [
        "",
        "Table II (SR % / SPL x 100 per goal category; mean over seeds)",
        f"{'variant':<14}" + "".join(f"{g:>14}" for g in (*GOALS, "all")),
    ]
    for m in ("no-gsp", "full", "no-gsp_gt", "full_gt"):
        rows = runs.get(m, [])
        if not rows:
            continue
        cells = []
        for g in (*GOALS, "all"):
            got = [r[g] for r in rows if g in r]
            cells.append(
                f"{np.mean([c['sr'] for c in got]):.1f}/{100 * np.mean([c['spl'] for c in got]):.1f}" if got else "-"
            )
        lines.append(f"{m.replace('_gt', ' +GT'):<14}" + "".join(f"{c:>14}" for c in cells))
    return "\n".join(lines)


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """McNemar's exact test, two-sided: the binomial test at 1/2 of the pairs only one side solves.

    ``only_a``, ``only_b``: the episodes only A, only B succeeds in. ``p = min(1, 2 P[X <= min])``, X ~
    Binomial(only_a + only_b, 1/2); 1 where no episode tells the two apart.

    Examples:
        >>> round(mcnemar_exact(23, 12), 3), mcnemar_exact(6, 0), mcnemar_exact(0, 0)
        (0.09, 0.03125, 1.0)
    """
    n, k = only_a + only_b, min(only_a, only_b)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0


def paired_tests(folder: str | Path, results: str = "results", max_steps: int = OBJECTNAV_MAX_STEPS) -> str:
    """The paired comparisons behind the tables, on the episodes two results share.

    HSPNav against −GSP for every pair of seeds (noisy labels, then +GT), and each network's +GT run
    against its noisy one (the same seed's network): the episodes only one of the two solves, and
    McNemar's exact p (:func:`mcnemar_exact`). Then each learned result's stops: the episodes that ended
    before ``max_steps``, and how many of those succeeded.
    """
    runs: dict[str, dict[int, dict[str, Any]]] = {}
    for f in sorted(Path(folder, results).glob("*.json")):
        recs = json.loads(f.read_text())["records"]
        if recs and all("episode" in r for r in recs):
            runs[f.stem] = {int(r["episode"]): r for r in recs}

    def seeds(name: str) -> list[str]:
        return sorted(k for k in runs if k.rsplit("_s", 1)[0] == name)

    pairs = [(a, b) for gt in ("", "_gt") for a in seeds(f"full{gt}") for b in seeds(f"no-gsp{gt}")]
    pairs += [(a, a.replace("_gt_", "_")) for v in ("full", "no-gsp") for a in seeds(f"{v}_gt")]
    lines = ["Paired tests (McNemar's exact, on the episodes both results ran): only A / only B succeeds, p"]
    for a, b in pairs:
        if b not in runs:
            continue
        shared = sorted(runs[a].keys() & runs[b].keys())
        only_a = sum(runs[a][e]["sr"] > runs[b][e]["sr"] for e in shared)
        only_b = sum(runs[b][e]["sr"] > runs[a][e]["sr"] for e in shared)
        p = mcnemar_exact(only_a, only_b)
        lines.append(f"{a:>14} vs {b:<14}{only_a:>4} / {only_b:<4} " + ("p < 0.001" if p < 0.001 else f"p = {p:.3f}"))
    lines += ["", "Stops (episodes that ended before the step limit): successful / all"]
    for name in (*seeds("no-gsp"), *seeds("full"), *seeds("no-gsp_gt"), *seeds("full_gt")):
        stops = [r for r in runs[name].values() if "steps" in r and r["steps"] < max_steps]
        lines.append(f"{name:>14}{sum(r['sr'] > 0 for r in stops):>5} / {len(stops)}")
    return "\n".join(lines)


def write_records(path: str | Path, method: str, records: list[dict[str, Any]], **meta: Any) -> Path:
    """``{"method", "records", **meta}`` as JSON (NaN distances as null).

    Written to a temporary file beside ``path`` and renamed, so that a reader (another process sharing an
    evaluation) never sees half a file.
    """
    clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()} for r in records]
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"method": method, **meta, "records": clean}, indent=1))
    os.replace(tmp, p)
    return p
