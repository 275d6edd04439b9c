"""AZHP's tables from scratch: Table 4 (variants, 3 seeds for base and full), Table 5 sweeps, houses.

Every run trains with the same budget in iterations — single-step pre-training (batches of 64), then
fine-tuning (imitation + auxiliary zone losses, then hierarchical TD) — through ``kgnav train azhp``, and is
evaluated on all of REVERIE val_seen (1,384) and val_unseen (3,433) through the runner and ``kgnav eval``'s
scorer with the official goal rule. A run folder that already holds its evaluations is not run again, so the
command resumes. It prints (and writes to ``OUT/tables.md``): mean ± std over seeds of SR and SPL, a paired
bootstrap 95 % CI of full − base on val_unseen, the zone diagnostics of every run, wall times, and the
houses table. Nothing is tuned on the evaluation splits: every number is a cited default or fixed here.

Run: ``python experiments/azhp/tables.py --out runs/azhp [--pretrain 150 --iterations 60] [--only base,full]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

VARIANTS = ("base", "heuristic", "ssm", "szp", "full")
NAMES = {"base": "Base-Net", "heuristic": "#1 heuristic", "ssm": "#2 + SSM", "szp": "#3 + SZP", "full": "#4 full"}
PAPER = {
    "base": (43.62, 28.20),
    "heuristic": (44.90, 31.63),
    "ssm": (46.95, 32.86),
    "szp": (49.50, 34.13),
    "full": (48.31, 36.63),
}
"""AZHP Table 4 (REVERIE val_unseen SR, SPL); its Base-Net row is DUET's."""
RATIOS = (0.0, 0.2, 0.3, 0.6, 0.8)
"""AZHP Table 5a's zone ratios (0.3 is the default)."""
THR_DS = (0.0, 3.0, 5.0, 6.0, 8.0)
"""AZHP Table 5b's THR_d values in metres (6 is the default)."""
SPLITS = ("val_seen", "val_unseen")
DIAGNOSTICS = (
    "partitions",
    "zones_per_partition",
    "ssm_switch_rate",
    "non_navigation_share",
    "exhausted_switches",
    "teacher_switches",
    "cap_switches",
)


def plan(seeds: int) -> list[dict[str, Any]]:
    """Every REVERIE run: name, variant, seed and overrides."""
    runs = [
        {"name": f"{v}-s{s}", "variant": v, "seed": s, "args": []}
        for s in range(seeds)
        for v in VARIANTS
        if s == 0 or v in ("base", "full")
    ]
    runs += [
        {"name": f"full-ratio{r}", "variant": "full", "seed": 0, "args": ["--ratio", str(r)]}
        for r in RATIOS
        if r != 0.3
    ]
    runs += [
        {"name": f"full-thrd{t:g}", "variant": "full", "seed": 0, "args": ["--thr-d", str(t)]}
        for t in THR_DS
        if t != 6.0
    ]
    return runs


def train(run: dict[str, Any], out: Path, a: argparse.Namespace, env: str = "reverie") -> dict[str, Any]:
    """Train and evaluate one run unless its evaluations exist; returns its results."""
    folder = out / run["name"]
    splits = SPLITS if env == "reverie" else ("val",)
    done = all((folder / f"eval_{s}.json").is_file() for s in splits)
    if not done:
        cmd = [
            sys.executable,
            "-m",
            "kgnav.cli",
            "train",
            "azhp",
            "--env",
            env,
            "--variant",
            run["variant"],
            "--seed",
            str(run["seed"]),
            "--pretrain-iterations",
            str(a.pretrain),
            "--iterations",
            str(a.iterations),
            "--threads",
            str(a.threads),
            "--out",
            str(folder),
            "--eval",
            *splits,
            *([] if env == "reverie" else ["--eval-episodes", str(a.house_eval)]),
            "--workers",
            str(a.workers),
            "--quiet",
            *run["args"],
        ]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        (folder / "wall.json").write_text(json.dumps({"seconds": time.perf_counter() - t0}))
    result: dict[str, Any] = {"run": run, "folder": folder}
    for s in splits:
        result[s] = json.loads((folder / f"eval_{s}.json").read_text())
    log = pd.read_csv(folder / "log.csv")
    result["train_s"] = float(log["elapsed_s"].iloc[-1])
    result["updates"] = len(log)
    fine = log[log["phase"] != "pretrain"]
    result["labels"] = {
        c: float(fine[c].mean()) for c in ("zp_rate", "zs_rate", "ssm_rate", "ssm_switch_label") if c in fine
    }
    return result


def per_episode(folder: Path, split: str) -> pd.DataFrame:
    """Per-episode SR and SPL of a run (its records file)."""
    return pd.read_csv(folder / f"records_{split}.csv").set_index("instr_id")[["sr", "spl"]]


def bootstrap(full: list[Path], base: list[Path], split: str, draws: int = 10_000) -> dict[str, tuple[float, ...]]:
    """Paired bootstrap over episodes of mean(full seeds) − mean(base seeds): mean and 95 % CI, SR and SPL."""
    f = sum(per_episode(p, split) for p in full) / len(full)
    b = sum(per_episode(p, split) for p in base) / len(base)
    d = (f - b).dropna()
    rng = np.random.default_rng(0)
    idx = rng.integers(len(d), size=(draws, len(d)))
    out = {}
    for col in ("sr", "spl"):
        x = d[col].to_numpy()
        means = x[idx].mean(1)
        out[col] = (100 * x.mean(), 100 * np.quantile(means, 0.025), 100 * np.quantile(means, 0.975))
    return out


def ms(values: list[float]) -> str:
    """Mean ± std in percent."""
    if len(values) == 1:
        return f"{100 * values[0]:.1f}"
    return f"{100 * statistics.mean(values):.1f} ± {100 * statistics.stdev(values):.1f}"


def tables(results: list[dict[str, Any]], houses: list[dict[str, Any]], a: argparse.Namespace) -> str:
    """The markdown tables."""
    by_variant: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        if not r["run"]["args"]:
            by_variant.setdefault(r["run"]["variant"], []).append(r)
    lines = [
        f"Budget per run: {a.pretrain} pre-training updates (64 single steps each) + {a.iterations} fine-tuning "
        f"updates (8 episodes each), the same for every variant; CPU, {a.threads} thread(s).",
        "",
        "| variant | seeds | val_seen SR | val_seen SPL | val_unseen SR | val_unseen SPL | paper SR / SPL "
        "| partitions / ep | zones / partition | SSM switch rate | non-nav share | train s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in VARIANTS:
        rs = by_variant.get(v, [])
        if not rs:
            continue
        cells = [ms([r[s][m] for r in rs]) for s in SPLITS for m in ("sr", "spl")]
        diag = [
            statistics.mean(r["val_unseen"]["diagnostics"].get(k, float("nan")) for r in rs) for k in DIAGNOSTICS[:4]
        ]
        p_sr, p_spl = PAPER[v]
        lines.append(
            f"| {NAMES[v]} | {len(rs)} | " + " | ".join(cells) + f" | {p_sr:.1f} / {p_spl:.1f} | "
            f"{diag[0]:.2f} | {diag[1]:.2f} | {100 * diag[2]:.1f} % | {100 * diag[3]:.1f} % | "
            f"{statistics.mean(r['train_s'] for r in rs):.0f} |"
        )
    if by_variant.get("full") and by_variant.get("base"):
        ci = bootstrap(
            [r["folder"] for r in by_variant["full"]], [r["folder"] for r in by_variant["base"]], "val_unseen"
        )
        lines += [
            "",
            "Full − Base-Net on val_unseen (mean over seeds, paired bootstrap over episodes, 95 % CI): "
            + "; ".join(f"{m.upper()} {x:+.2f} [{lo:+.2f}, {hi:+.2f}]" for m, (x, lo, hi) in ci.items()),
        ]
    lines += [
        "",
        "Training label rates (per decision, fine-tuning): "
        + "; ".join(
            f"{NAMES[v]}: "
            + ", ".join(
                f"{k} {np.mean([r['labels'].get(k, np.nan) for r in rs]):.2f}"
                for k in ("zp_rate", "zs_rate", "ssm_rate", "ssm_switch_label")
            )
            for v, rs in by_variant.items()
        ),
    ]
    sweeps = {r["run"]["name"]: r for r in results}
    for title, key, values, flag in (("ratio", "ratio", RATIOS, 0.3), ("THR_d (m)", "thrd", THR_DS, 6.0)):
        row = []
        for x in values:
            r = sweeps.get("full-s0") if x == flag else sweeps.get(f"full-{key}{x if key == 'ratio' else f'{x:g}'}")
            if r is not None:
                row.append(
                    f"| {x:g}{' (default)' if x == flag else ''} | {100 * r['val_unseen']['sr']:.1f} | "
                    f"{100 * r['val_unseen']['spl']:.1f} | {r['val_unseen']['diagnostics']['partitions']:.2f} |"
                )
        if row:
            lines += [
                "",
                f"Table 5 sweep of {title} (full AZHP, seed 0, val_unseen):",
                "",
                f"| {title} | SR | SPL | partitions / ep |",
                "|---|---|---|---|",
                *row,
            ]
    if houses:
        lines += [
            "",
            f"Procedural houses (seed 0, {a.house_eval} held-out episodes):",
            "",
            "| variant | SR | SPL | partitions / ep | non-nav share |",
            "|---|---|---|---|---|",
        ]
        for r in houses:
            e = r["val"]
            lines.append(
                f"| {NAMES[r['run']['variant']]} | {100 * e['sr']:.1f} | {100 * e['spl']:.1f} | "
                f"{e['diagnostics'].get('partitions', float('nan')):.2f} | "
                f"{100 * e['diagnostics'].get('non_navigation_share', float('nan')):.1f} % |"
            )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/azhp", help="folder of the runs (default runs/azhp)")
    p.add_argument("--pretrain", type=int, default=150, help="pre-training updates per run (default 150)")
    p.add_argument("--iterations", type=int, default=60, help="fine-tuning updates per run (default 60)")
    p.add_argument("--seeds", type=int, default=3, help="seeds of base and full (default 3)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--workers", type=int, default=2, help="evaluation processes (default 2)")
    p.add_argument("--only", help="comma-separated run names (default: all of the plan)")
    p.add_argument("--houses", action="store_true", help="also the houses table")
    p.add_argument("--house-eval", type=int, default=500, help="held-out house episodes (default 500)")
    p.add_argument("--report", action="store_true", help="only print the tables of the runs done so far")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = plan(a.seeds)
    if a.only:
        keep = set(a.only.split(","))
        todo = [r for r in todo if r["name"] in keep]
    results = []
    for run in todo:
        if a.report and not (out / run["name"] / "eval_val_unseen.json").is_file():
            continue
        results.append(train(run, out, a))
    houses = []
    if a.houses:
        for v in VARIANTS:
            run = {"name": f"house-{v}", "variant": v, "seed": 0, "args": []}
            if a.report and not (out / run["name"] / "eval_val.json").is_file():
                continue
            houses.append(train(run, out, a, env="house"))
    text = tables(results, houses, a)
    (out / "tables.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
