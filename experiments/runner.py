"""The experiment runner: every table row trained per seed, scored beside the baselines, compared over seeds.

An experiment is a folder ``experiments/<name>/`` whose ``experiment.py`` defines ``EXPERIMENT``
(:class:`Experiment`): the system, the training options every row shares (one budget for all), the rows
(each its own options), the seeds, the evaluation (``kgnav run`` options: environment, split, episodes)
and the non-learned baselines to run on the same episodes. The runner

1. trains each (row, seed) with ``kgnav train <system> ... --seed S --out runs/<row>-s<S>`` (a complete run
   is kept, an interrupted one resumed), ``--jobs`` at a time;
2. evaluates each run and each baseline (per seed) with ``kgnav run ... --records``: per-episode records;
3. writes ``results.json`` and ``table.md``: each row's mean ± std over seeds, and every row's difference
   from the reference row **paired by seed** (mean with a 95 % t interval over the seed-level
   differences, :func:`kgnav.eval.stats.paired_over_seeds`), the episode-level paired bootstrap as a second
   figure; and ``curves.png``, each row's training curves (log.csv, mean over seeds).

The evaluation split is the table's: nothing is tuned on it (every option is fixed in ``experiment.py``).

Run: ``python experiments/runner.py experiments/azhp [--jobs 2] [--seeds 0 1 2] [--stage train|eval|table]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Experiment", "Row", "load", "main"]


@dataclass(frozen=True)
class Row:
    """A learned row: its own ``kgnav train`` options, and ``kgnav run`` options its evaluation adds.

    Attributes:
        train: Options after the experiment's shared ones (``--variant NK``).
        evaluate: Options after the experiment's evaluation ones (``--wrapper assistant``).
        of: Score the runs of this other row instead of training its own (the same weights evaluated another
            way: a policy trained with the assistant, run without it); ``train`` is then empty.
        against: A row or baseline this row is also read against, paired the same way (its floor: for a
            policy helped by an assistant, the assistant helping a random walker).
    """

    train: tuple[str, ...] = ()
    evaluate: tuple[str, ...] = ()
    of: str = ""
    against: str = ""


@dataclass(frozen=True)
class Experiment:
    """One table: rows of one system trained per seed, and baselines, on the same evaluation episodes.

    Attributes:
        system: The registry name (``kgnav train <system>``).
        train: Options every row trains with (the shared budget).
        rows: Row name -> a :class:`Row` (or just its ``kgnav train`` options).
        reference: The row every other row (and baseline) is compared with.
        seeds: Training seeds (each row and baseline runs on every one).
        evaluate: ``kgnav run`` options of every evaluation (``--env``, ``--split``, ``--episodes``, ...).
        baselines: Non-learned rows: name -> the ``kgnav run`` options that add the planner (``--planner
            random``, ``--wrapper assistant``), run on the same episodes and seeds.
        metrics: Metrics of the table (columns of the per-episode records).
        eval_seed: The ``kgnav run --seed`` of every evaluation (``None``: each run's training seed). Where
            the seed picks the episodes' houses (house, asknav, objectnav) it is fixed, so that every row
            and seed meets the same held-out episodes.
        title: The table's title.
        notes: Lines printed under the table (what it is read against).
        snapshot_every: Keep each run's weights every that many updates (``--snapshot-every``) ...
        curve: ... and score every kept snapshot with these ``kgnav run`` options (plus the row's own): a
            fixed held-out slice of the **training** distribution (val_seen: the training scenes, episodes
            never trained on; never the table's split), the learning curve of ``curves.png``.
        curve_seed: The ``--seed`` of those runs (``None``: each run's training seed, where the seed picks
            the training houses).
    """

    system: str
    train: tuple[str, ...]
    rows: dict[str, Row | tuple[str, ...]]
    reference: str
    seeds: tuple[int, ...] = (0, 1, 2)
    evaluate: tuple[str, ...] = ()
    baselines: dict[str, tuple[str, ...]] = field(default_factory=lambda: {"random": ("--planner", "random")})
    metrics: tuple[str, ...] = ("sr", "spl")
    eval_seed: int | None = None
    title: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)
    snapshot_every: int | None = None
    curve: tuple[str, ...] = ()
    curve_seed: int | None = None

    def __post_init__(self) -> None:
        if self.reference not in self.rows:
            raise ValueError(f"reference {self.reference!r} is not a row ({', '.join(self.rows)})")
        if set(self.rows) & set(self.baselines):
            raise ValueError(f"a row and a baseline share a name: {sorted(set(self.rows) & set(self.baselines))}")
        for name in self.rows:
            against = self.row(name).against
            if against and against not in {*self.rows, *self.baselines} - {name}:
                raise ValueError(f"row {name!r} is read against {against!r}: name another row or a baseline")
            of = self.row(name).of
            if of and (of not in self.rows or self.row(of).of or self.row(name).train):
                raise ValueError(f"row {name!r} scores the runs of {of!r}: name a row that trains, and train nothing")

    def row(self, name: str) -> Row:
        """The row ``name`` as a :class:`Row`."""
        row = self.rows[name]
        return row if isinstance(row, Row) else Row(train=tuple(row))


def load(folder: str | Path) -> Experiment:
    """The ``EXPERIMENT`` of ``folder/experiment.py``."""
    path = Path(folder) / "experiment.py"
    spec = importlib.util.spec_from_file_location(f"experiment_{Path(folder).name}", path)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    experiment: Experiment = module.EXPERIMENT
    return experiment


def _kgnav(args: Sequence[str], log: Path) -> None:
    """Run ``kgnav ARGS`` in a fresh process (one torch thread), its output appended to ``log``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with log.open("a") as fh:
        fh.write(f"$ kgnav {' '.join(args)}\n")
        fh.flush()
        done = subprocess.run(
            [sys.executable, "-m", "kgnav.cli", *args], stdout=fh, stderr=subprocess.STDOUT, env=env, check=False
        )
    if done.returncode != 0:
        raise RuntimeError(f"`kgnav {' '.join(args)}` exited {done.returncode}; see {log}")


def _jobs(out: Path, exp: Experiment, seeds: Sequence[int]) -> tuple[list[list[str]], list[list[str]]]:
    """The training commands still to run, then the evaluation commands (learned rows and baselines)."""
    train, evaluate = [], []
    for name in exp.rows:
        row = exp.row(name)
        for seed in seeds:
            run = out / "runs" / f"{row.of or name}-s{seed}"
            if row.of:  # another row's runs, scored this row's way
                records = out / "records" / f"{name}-s{seed}.csv"
                if (run / "COMPLETE").is_file() and not records.is_file():
                    evaluate.append(_run(exp, [*row.evaluate, "--checkpoint", str(run)], seed, records))
                continue
            if not (run / "COMPLETE").is_file():
                train.append(["train", exp.system, *exp.train, *row.train, "--seed", str(seed), "--out", str(run)])
                train[-1].append("--quiet")
                if exp.snapshot_every:
                    train[-1] += ["--snapshot-every", str(exp.snapshot_every)]
            for snapshot in sorted(run.rglob("snapshots/weights-*.safetensors")) if exp.curve else ():
                records = out / "curves" / f"{name}-s{seed}-{snapshot.stem.split('-')[-1]}.csv"
                if not records.is_file():
                    planner = get_planner(exp.system)
                    who = [*row.evaluate, "--planner", planner, "--checkpoint", str(snapshot), "--allow-partial"]
                    at = seed if exp.curve_seed is None else exp.curve_seed
                    evaluate.append(_run(exp, who, at, records, options=exp.curve))
            records = out / "records" / f"{name}-s{seed}.csv"
            if (run / "COMPLETE").is_file() and not records.is_file():  # a run still training is scored later
                evaluate.append(_run(exp, [*row.evaluate, "--checkpoint", str(run)], seed, records))
    for name, options in exp.baselines.items():
        for seed in seeds[:1] if exp.eval_seed is not None else seeds:  # a fixed seed: one run serves all
            records = out / "records" / f"{name}-s{seed}.csv"
            if not records.is_file():
                evaluate.append(_run(exp, list(options), seed, records))
    return train, evaluate


def _share_baselines(out: Path, exp: Experiment, seeds: Sequence[int]) -> None:
    """With a fixed ``eval_seed`` a baseline's run is the same for every seed: copy the first seed's files."""
    import shutil

    if exp.eval_seed is None or not seeds:
        return
    for name in exp.baselines:
        for suffix in (".csv", ".json"):
            first = out / "records" / f"{name}-s{seeds[0]}{suffix}"
            for seed in seeds[1:]:
                copy = out / "records" / f"{name}-s{seed}{suffix}"
                if first.is_file() and not copy.is_file():
                    shutil.copyfile(first, copy)


def get_planner(system: str) -> str:
    """The planner that runs a ``system`` run (the registry's)."""
    from kgnav.registry import get

    planner: str = get("system", system).planner
    return planner


def _run(exp: Experiment, who: list[str], seed: int, records: Path, options: Sequence[str] | None = None) -> list[str]:
    """A ``kgnav run`` command: the evaluation (``options=None``; at ``eval_seed``) or a curve point (at ``seed``)."""
    predictions = records.with_suffix(".json")
    at = seed if exp.eval_seed is None or options is not None else exp.eval_seed
    base = exp.evaluate if options is None else options
    return ["run", *base, *who, "--seed", str(at), "--records", str(records), "--out", str(predictions)]


def run_all(folder: Path, exp: Experiment, seeds: Sequence[int], jobs: int, stage: str, quiet: bool = False) -> None:
    """Train and evaluate what is missing, ``jobs`` processes at a time (a progress bar per stage)."""
    from tqdm.auto import tqdm

    for sub in ("runs", "records", "curves"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    log = folder / "runner.log"
    train, evaluate = _jobs(folder, exp, seeds)
    with ThreadPoolExecutor(jobs) as pool:
        if stage in ("all", "train"):
            print(f"training {len(train)} runs ({jobs} at a time; log: {log})", file=sys.stderr)
            list(tqdm(pool.map(lambda a: _kgnav(a, log), train), total=len(train), desc="train", disable=quiet))
        if stage in ("all", "eval"):
            _, evaluate = _jobs(folder, exp, seeds)
            print(f"evaluating {len(evaluate)} runs and baselines", file=sys.stderr)
            done = pool.map(lambda a: _kgnav(a, log), evaluate)
            list(tqdm(done, total=len(evaluate), desc="evaluate", disable=quiet))
            _share_baselines(folder, exp, seeds)


def _records(folder: Path, name: str, seeds: Sequence[int]) -> dict[int, Any]:
    import pandas as pd

    out = {}
    for seed in seeds:
        path = folder / "records" / f"{name}-s{seed}.csv"
        if path.is_file():
            out[seed] = pd.read_csv(path).set_index("episode").sort_index()
    return out


def results(folder: Path, exp: Experiment, seeds: Sequence[int]) -> dict[str, Any]:
    """Per-row means over seeds, each row's paired difference from the reference and its floor (``results.json``)."""
    names = [*exp.rows, *exp.baselines]
    recs = {name: _records(folder, name, seeds) for name in names}
    reference = recs[exp.reference]
    out: dict[str, Any] = {"seeds": list(seeds), "rows": {}, "kind": {}}
    for name in names:
        have = recs[name]
        row: dict[str, Any] = {"seeds": sorted(have), "episodes": int(min((len(r) for r in have.values()), default=0))}
        for metric in exp.metrics:
            means = {s: float(r[metric].mean()) for s, r in have.items() if metric in r}
            if not means:
                continue
            values = list(means.values())
            row[metric] = {
                "mean": statistics.mean(values),
                "std": statistics.stdev(values) if len(values) > 1 else math.nan,
                "by_seed": means,
            }
            if name != exp.reference and (diff := _paired(have, reference, metric)) is not None:
                row[metric]["vs_reference"] = diff
            against = exp.row(name).against if name in exp.rows else ""
            if against and (diff := _paired(have, recs[against], metric)) is not None:
                row[metric]["vs_against"] = {"row": against, **diff}
        out["rows"][name] = row
        out["kind"][name] = "learned" if name in exp.rows else "baseline"
    return out


def _paired(have: dict[int, Any], other: dict[int, Any], metric: str) -> dict[str, list[float]] | None:
    """``have`` minus ``other`` on ``metric``: over seeds (paired by seed) and over shared episodes."""
    import numpy as np

    from kgnav.eval.stats import episode_bootstrap, paired_over_seeds

    means = {s: float(r[metric].mean()) for s, r in have.items() if metric in r}
    ref = {s: float(r[metric].mean()) for s, r in other.items() if metric in r}
    shared = sorted(set(means) & set(ref))
    if not shared:
        return None
    seeds_diff = paired_over_seeds({s: means[s] for s in shared}, {s: ref[s] for s in shared})
    episodes = sorted(set.intersection(*(set(have[s].index) & set(other[s].index) for s in shared)))
    a = np.stack([have[s].loc[episodes, metric].to_numpy(float) for s in shared])
    b = np.stack([other[s].loc[episodes, metric].to_numpy(float) for s in shared])
    both = ~(np.isnan(a).any(0) | np.isnan(b).any(0))  # sr_far: only far starts; path_ratio: successes
    boot = episode_bootstrap(a[:, both], b[:, both], draws=4000) if both.any() else None
    return {
        "over_seeds": [seeds_diff.mean, seeds_diff.low, seeds_diff.high, seeds_diff.p],
        "over_episodes": [math.nan] * 3 if boot is None else [boot.mean, boot.low, boot.high],
    }


def table(exp: Experiment, res: dict[str, Any]) -> str:
    """The Markdown table of :func:`results`."""
    head = ["row", "kind", *(m.upper() for m in exp.metrics)]
    head += [f"Δ{m.upper()} vs {exp.reference} (seeds)" for m in exp.metrics]
    head += [f"Δ{m.upper()} (episodes)" for m in exp.metrics]
    first = exp.metrics[0]
    floors = any(exp.row(n).against for n in exp.rows)
    if floors:
        head.append(f"Δ{first.upper()} vs its floor (seeds)")
    lines = [f"### {exp.title or exp.system}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, row in res["rows"].items():
        cells = [name, res["kind"][name]]
        for m in exp.metrics:
            v = row.get(m)
            cells.append("-" if v is None else _pm(v["mean"], v["std"], m))
        for key in ("over_seeds", "over_episodes"):
            for m in exp.metrics:
                d = row.get(m, {}).get("vs_reference")
                cells.append("" if d is None else _interval(*d[key][:3], m))
        if floors:
            d = row.get(first, {}).get("vs_against")
            cells.append("" if d is None else f"{_interval(*d['over_seeds'][:3], first)} vs {d['row']}")
        lines.append("| " + " | ".join(cells) + " |")
    seeds = ", ".join(map(str, res["seeds"]))
    lines += [
        "",
        f"Means over seeds {seeds} (± std over seeds), rates in %. Δ: the row minus {exp.reference}, paired by seed: "
        "the mean of the seed-level differences with a 95 % t interval over seeds; beside it the paired bootstrap over "
        "episodes (episode sampling only, not training luck).",
        *([""] + list(exp.notes) if exp.notes else []),
    ]
    return "\n".join(lines) + "\n"


RAW = ("path_ratio", "ne", "tl", "steps", "invalid")
"""Metrics shown as they are (a ratio, metres, counts); every other metric is a rate, shown in %."""


def _pm(mean: float, std: float, metric: str = "sr") -> str:
    k, f = (1, ".3f") if metric in RAW else (100, ".1f")
    if math.isnan(mean):
        return "-"
    return f"{k * mean:{f}}" if math.isnan(std) else f"{k * mean:{f}} ± {k * std:{f}}"


def _interval(mean: float, low: float, high: float, metric: str = "sr") -> str:
    k, f = (1, "+.3f") if metric in RAW else (100, "+.1f")
    if math.isnan(mean):
        return ""
    if math.isnan(low):
        return f"{k * mean:{f}} (1 seed)"
    return f"{k * mean:{f}} [{k * low:{f}}, {k * high:{f}}]"


def curves(folder: Path, exp: Experiment, seeds: Sequence[int]) -> Path | None:
    """``curves.png``: each row's training loss (and every logged success column), mean over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    logs = {
        row: [pd.read_csv(p) for s in seeds if (p := _training_log(folder / "runs" / f"{row}-s{s}")) is not None]
        for row in exp.rows
        if not exp.row(row).of
    }
    if not any(logs.values()):
        return None
    columns = ["loss"] + sorted(
        {
            c
            for frames in logs.values()
            for f in frames
            for c in f.columns
            if c in ("success", "sr", "osr") and f[c].notna().any()
        }
    )
    slices = _slice_curves(folder, exp, seeds)
    panels = len(columns) + bool(slices)
    fig, axes = plt.subplots(1, panels, figsize=(4.5 * panels, 3.2), squeeze=False)
    if slices:
        ax = axes[0][-1]
        for row, points in slices.items():
            ax.plot([u for u, _ in points], [100 * v for _, v in points], marker="o", label=row)
        ax.set_xlabel("update")
        ax.set_title(f"{exp.metrics[0].upper()} (%) on a slice of the training distribution")
    for ax, column in zip(axes[0], columns, strict=False):
        for row, frames in logs.items():
            frames = [f for f in frames if column in f]
            if not frames:
                continue
            # a run killed after its last checkpoint trains those updates again; runs from before the loop
            # truncated its log on resume logged them twice: the last row of an update is the one that counts
            series = [f.drop_duplicates("iteration", keep="last").set_index("iteration")[column] for f in frames]
            mean = pd.concat(series, axis=1).mean(axis=1)
            window = max(1, len(mean) // 20)
            ax.plot(mean.index, mean.rolling(window, min_periods=1).mean(), label=row)
        ax.set_xlabel("update")
        ax.set_title(column)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    path = folder / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _training_log(run: Path) -> Path | None:
    """A run's ``log.csv``; for a run of stages (SF-ODNav's ``encoder/``, ``sf/``), the stage that snapshots."""
    if (run / "log.csv").is_file():
        return run / "log.csv"
    stages = [p.parent for p in sorted(run.glob("*/log.csv"))]
    snapshotting = [stage for stage in stages if (stage / "snapshots").is_dir()]
    chosen = snapshotting or stages
    return chosen[-1] / "log.csv" if chosen else None


def _slice_curves(folder: Path, exp: Experiment, seeds: Sequence[int]) -> dict[str, list[tuple[int, float]]]:
    """Per row: (update, the first metric on the training slice, mean over the seeds that have it)."""
    import pandas as pd

    out: dict[str, list[tuple[int, float]]] = {}
    for row in (r for r in exp.rows if not exp.row(r).of):
        by_update: dict[int, list[float]] = {}
        for seed in seeds:
            for path in (folder / "curves").glob(f"{row}-s{seed}-*.csv"):
                frame = pd.read_csv(path)
                if exp.metrics[0] in frame:
                    by_update.setdefault(int(path.stem.split("-")[-1]), []).append(float(frame[exp.metrics[0]].mean()))
        if by_update:
            out[row] = [(u, statistics.mean(v)) for u, v in sorted(by_update.items())]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folder", type=Path, help="the experiment's folder (experiments/<name>)")
    p.add_argument("--seeds", type=int, nargs="+", help="seeds (default: the experiment's)")
    p.add_argument("--jobs", type=int, default=2, help="processes at once (default 2)")
    p.add_argument("--stage", choices=("all", "train", "eval", "table"), default="all")
    p.add_argument("--out", type=Path, help="where runs and results go (default: the experiment's folder)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    a = p.parse_args(argv)
    exp = load(a.folder)
    seeds = tuple(a.seeds or exp.seeds)
    out = a.out or a.folder
    out.mkdir(parents=True, exist_ok=True)
    if a.stage != "table":
        run_all(out, exp, seeds, a.jobs, a.stage, quiet=a.quiet)
    res = results(out, exp, seeds)
    res["curves"] = _slice_curves(out, exp, seeds)
    (out / "results.json").write_text(json.dumps(res, indent=1))
    text = table(exp, res)
    (out / "table.md").write_text(text)
    curves(out, exp, seeds)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
