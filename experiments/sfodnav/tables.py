"""SF-ODNav's Table I and the Fig. 4 / Fig. 5 analogues from scratch, on CPU.

Table I: every variant (SF-ODNav, its five ablations, DSFN, DSFN-Siamese) trained with the same budgets
(encoder updates, successor-feature updates) per seed and world, evaluated by all-pairs OSR / PR on a
held-out appearance seed (the renders an encoder never saw: SF-ODNav's sim-to-real analogue); the DQN
baseline fine-tuned per goal on a fixed goal sample (SF-ODNav on the same sample beside it); the exact
successor features on one-hot states and raw pixels as ceiling and floor. Variants that share an encoder
recipe (SF-ODNav, w/o multi-step, w/o perturbation) share the trained encoder. Fig. 4: SF layers on X1
(OSR on X1 and zero-shot on X2 against updates), then X2 from the X1 layers and from scratch. Fig. 5:
encoders from E1, E2, E1+E2 and E3, SF layers on E3. Finished runs are reused (the command resumes).

Run: ``python experiments/sfodnav/tables.py --out runs/sfodnav [--worlds env1 env2] [--seeds 3]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from kgnav.envs.grid_env import layout
from kgnav.systems.sfodnav.dqn import DQNConfig, train_goal_dqn
from kgnav.systems.sfodnav.evaluate import curve_evaluation, evaluate_sfodnav, state_features
from kgnav.systems.sfodnav.learner import train_sfodnav
from kgnav.systems.sfodnav.model import VARIANTS, SFODNavConfig, load_sfodnav, world_images
from kgnav.systems.sfodnav.pairs import bound_rows, roll_all

ROWS = (
    "dsfn",
    "dsfn-siamese",
    "sfodnav",
    "no-recon",
    "no-siamese",
    "no-contrastive",
    "no-multistep",
    "no-perturbation",
)
LABELS = {
    "dsfn": "DSFN (reconstruction only)",
    "dsfn-siamese": "DSFN-Siamese",
    "sfodnav": "SF-ODNav",
    "no-recon": "SF-ODNav w/o reconstruction",
    "no-siamese": "SF-ODNav w/o siamese",
    "no-contrastive": "SF-ODNav w/o contrastive",
    "no-multistep": "SF-ODNav w/o multi-step",
    "no-perturbation": "SF-ODNav w/o perturbation",
}
PAPER = {
    "env1": {
        "dqn": (36.16, 1.944),
        "dsfn": (38.99, 1.691),
        "dsfn-siamese": (47.65, 1.569),
        "sfodnav": (71.34, 1.308),
        "no-recon": (68.76, 1.339),
        "no-siamese": (65.82, 1.347),
        "no-contrastive": (66.22, 1.326),
        "no-multistep": (54.61, 1.511),
        "no-perturbation": (68.40, 1.322),
    },
    "env2": {
        "dqn": (41.36, 1.899),
        "dsfn": (42.27, 1.624),
        "dsfn-siamese": (51.38, 1.514),
        "sfodnav": (90.06, 1.198),
        "no-recon": (85.91, 1.231),
        "no-siamese": (80.51, 1.294),
        "no-contrastive": (81.48, 1.282),
        "no-multistep": (71.16, 1.308),
        "no-perturbation": (87.14, 1.216),
    },
}
"""SF-ODNav Table I (OSR %, PR)."""
HELD_OUT = 1000
"""Appearance seed of the evaluation renders (training renders use 0)."""


def encoder_owner(variant: str) -> str:
    """The first variant of :data:`ROWS` with the same encoder recipe (whose encoder this one reuses)."""
    r = VARIANTS[variant]
    for v in ROWS:
        o = VARIANTS[v]
        if (o.recon, o.siamese, o.contrastive) == (r.recon, r.siamese, r.contrastive):
            return v
    return variant


def trained(folder: Path, cfg: SFODNavConfig, a: argparse.Namespace, seed: int, **kw: Any) -> Path:
    """``folder`` trained (skipped when its model exists); returns it."""
    if not (folder / "COMPLETE").is_file():
        t0 = time.perf_counter()
        train_sfodnav(
            cfg,
            folder,
            encoder_iterations=a.encoder_iterations,
            sf_iterations=a.sf_iterations,
            seed=seed,
            threads=a.threads,
            quiet=a.quiet,
            **kw,
        )
        (folder / "wall.json").write_text(json.dumps({"seconds": time.perf_counter() - t0}))
    return folder


def evaluated(folder: Path, world: str, cfg: SFODNavConfig, goals: np.ndarray) -> dict[str, Any]:
    """All-pairs results of a trained run on the held-out and the training renders, and on the goal sample."""
    path = folder / "eval.json"
    if path.is_file():
        return json.loads(path.read_text())  # type: ignore[no-any-return]
    model = load_sfodnav(folder)
    out = {
        "held_out": evaluate_sfodnav(model, world, cfg, appearance_seed=HELD_OUT),
        "training_renders": evaluate_sfodnav(model, world, cfg, appearance_seed=cfg.appearance_seed),
        "goal_sample": evaluate_sfodnav(model, world, cfg, appearance_seed=HELD_OUT, goals=goals),
    }
    path.write_text(json.dumps(out, indent=1))
    return out


def table_one(a: argparse.Namespace, out: Path) -> list[str]:
    """Table I rows for every world: mean ± std over seeds of OSR and PR."""
    lines = []
    for world in a.worlds:
        grid = layout(world)
        goals = np.sort(np.random.default_rng(7).choice(grid.num_states, a.dqn_goals, replace=False))
        rows: dict[str, list[dict[str, Any]]] = {}
        for seed in range(a.seeds):
            for v in ROWS:
                cfg = SFODNavConfig(variant=v, world=world)
                folder = out / world / f"{v}-s{seed}"
                owner = encoder_owner(v)
                kw: dict[str, Any] = {}
                if owner != v:
                    kw["encoder_from"] = trained(out / world / f"{owner}-s{seed}", SFODNavConfig(owner, world), a, seed)
                trained(folder, cfg, a, seed, **kw)
                rows.setdefault(v, []).append(evaluated(folder, world, cfg, goals))
            rows.setdefault("dqn", []).append(dqn(out / world / f"sfodnav-s{seed}", world, goals, a, seed))
        bounds_path = out / world / "bounds.json"
        if not bounds_path.is_file():
            images = world_images(world, SFODNavConfig(world=world), HELD_OUT)[0]
            bounds_path.write_text(json.dumps(bound_rows(grid, images), indent=1))
        bounds = json.loads(bounds_path.read_text())
        lines += [
            "",
            f"**{world}** ({grid.num_states:,} states; {a.seeds} seed(s); held-out appearance seed "
            f"{HELD_OUT}; {a.encoder_iterations} encoder + {a.sf_iterations} SF updates per run)",
            "",
            "| method | OSR % | PR | timeout % | invalid % | OSR % training renders | paper OSR % / PR |",
            "|---|---|---|---|---|---|---|",
        ]
        g_label = f"goal sample ({a.dqn_goals} goals)"
        for v in ("dqn", *ROWS):
            rs = rows[v]
            if v == "dqn":
                held = [r["goal_sample"] for r in rs]
                train_r = ["-"]
                name = f"DQN fine-tuned per goal, {g_label}"
            else:
                held = [r["held_out"] for r in rs]
                train_r = [fmt([r["training_renders"]["osr"] for r in rs])]
                name = LABELS[v]
            p_osr, p_pr = PAPER.get(world, {}).get(v, (float("nan"), float("nan")))
            lines.append(
                f"| {name} | {fmt([h['osr'] for h in held])} | {fmt([h['pr'] for h in held], 1, 3)} | "
                f"{fmt([h['timeout'] for h in held])} | {fmt([h['invalid'] for h in held])} | "
                f"{train_r[0]} | {p_osr:.2f} / {p_pr:.3f} |"
            )
            if v == "sfodnav":
                same = [r["goal_sample"] for r in rs]
                lines.append(
                    f"| SF-ODNav, {g_label} | {fmt([h['osr'] for h in same])} | "
                    f"{fmt([h['pr'] for h in same], 1, 3)} | {fmt([h['timeout'] for h in same])} | "
                    f"{fmt([h['invalid'] for h in same])} | - | - |"
                )
        for name, b in bounds.items():
            lines.append(
                f"| exact SF on {name} (γ 0.95) | {100 * b['osr']:.2f} | {b['pr']:.3f} | "
                f"{100 * b['timeout']:.2f} | {100 * b['invalid']:.2f} | - | - |"
            )
    return lines


def encoder_probe(run: Path, label: str) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """What a trained run's encoder allows, on the held-out renders of its world.

    The mean cosine of φ by step distance, and the all-pairs results of the exact successor features on
    φ (γ 0.95, 0.99): the ceiling the encoder sets for any SF layers.
    """
    from kgnav.systems.sfodnav.pairs import exact_successor_features, greedy_actions

    model = load_sfodnav(run)
    world = model.config.world
    grid = layout(world)
    phi = state_features(model.encoder, world, model.config, HELD_OUT).double().numpy()
    cos, d = phi @ phi.T, grid.step_distances
    bands = {
        f"{lo}-{hi}": float(cos[(d >= lo) & (d <= hi)].mean())
        for lo, hi in ((1, 2), (3, 5), (6, 10), (11, 20), (21, 40), (41, 10_000))
    }
    rows = {}
    for gamma in (0.95, 0.99):
        psi = exact_successor_features(grid, phi, gamma).float()
        rows[f"exact ψ on {label}, γ {gamma}"] = roll_all(grid, greedy_actions(psi)).summary(grid)
    return bands, rows


def probe(runs: list[str]) -> list[str]:
    """``--probe``: :func:`encoder_probe` of other runs (e.g. a ``kgnav train sfodnav --drop-near 10`` one)."""
    lines = [
        "",
        "| run | cosine by steps: 1-2, 3-5, 6-10, 11-20, 21-40, 41+ | exact ψ OSR % (γ 0.95 / 0.99) |",
        "|---|---|---|",
    ]
    for run in runs:
        bands, rows = encoder_probe(Path(run), "φ")
        osr = " / ".join(f"{100 * r['osr']:.2f}" for r in rows.values())
        lines.append(f"| {run} | {', '.join(f'{v:.3f}' for v in bands.values())} | {osr} |")
    return lines


def diagnostics(a: argparse.Namespace, out: Path) -> list[str]:
    """Why the learned rows sit where they do.

    φ's similarity against step distance, exact ψ on the learned φ, and exact ψ on smooth place features
    (what the successor-feature policy does with place-like φ).
    """
    from kgnav.systems.sfodnav.pairs import exact_successor_features, greedy_actions

    lines = []
    for world in a.worlds:
        path = out / world / "diagnostics.json"
        if not path.is_file():
            grid = layout(world)
            bands, rows = encoder_probe(out / world / "sfodnav-s0", "SF-ODNav's φ")
            cells = grid.cells.astype(np.float64)
            here, heading = cells[np.arange(grid.num_states) // 4], np.arange(grid.num_states) % 4
            for width in (1.0, 3.0):
                k = np.exp(-((here[:, None, :] - cells[None, :, :]) ** 2).sum(-1) / (2 * width**2))
                place = (k[:, :, None] * np.eye(4)[heading][:, None, :]).reshape(grid.num_states, -1)
                place /= np.linalg.norm(place, axis=1, keepdims=True)
                psi = exact_successor_features(grid, place, 0.95).float()
                rows[f"exact ψ on place features (Gaussian, {width:g} cells), γ 0.95"] = roll_all(
                    grid, greedy_actions(psi)
                ).summary(grid)
            stay = np.full((grid.num_states, grid.num_states), 2, np.int8)
            rows["always stay"] = roll_all(grid, stay).summary(grid)
            path.write_text(json.dumps({"cos_by_steps": bands, "rows": rows}, indent=1))
        diag = json.loads(path.read_text())
        lines += [
            "",
            f"Diagnostics on {world} (held-out renders): mean cosine of SF-ODNav's φ by step distance — "
            + ", ".join(f"{k} steps {v:.3f}" for k, v in diag["cos_by_steps"].items()),
            "",
            "| features | OSR % | PR |",
            "|---|---|---|",
        ]
        lines += [f"| {k} | {100 * r['osr']:.2f} | {r['pr']:.3f} |" for k, r in diag["rows"].items()]
    return lines


def dqn(sf_run: Path, world: str, goals: np.ndarray, a: argparse.Namespace, seed: int) -> dict[str, Any]:
    """The per-goal DQN on the frozen SF-ODNav encoder of the same seed, on the goal sample."""
    path = sf_run / "dqn.json"
    if path.is_file():
        return json.loads(path.read_text())  # type: ignore[no-any-return]
    model = load_sfodnav(sf_run)
    cfg, grid = model.config, layout(world)
    phi = state_features(model.encoder, world, cfg, cfg.appearance_seed)
    phi_eval = state_features(model.encoder, world, cfg, HELD_OUT)
    actions = train_goal_dqn(grid, phi, goals, DQNConfig(iterations=a.dqn_iterations), seed=seed, phi_eval=phi_eval)
    out = {"goal_sample": roll_all(grid, actions, goals).summary(grid)}
    path.write_text(json.dumps(out, indent=1))
    return out


def fmt(values: list[float], scale: float = 100.0, digits: int = 2) -> str:
    """Mean ± std (scaled)."""
    x = [scale * v for v in values if v == v]
    if not x:
        return "-"
    if len(x) == 1:
        return f"{x[0]:.{digits}f}"
    return f"{statistics.mean(x):.{digits}f} ± {statistics.stdev(x):.{digits}f}"


def figures(a: argparse.Namespace, out: Path) -> list[str]:
    """Fig. 4 (X1 -> X2) and Fig. 5 (encoders from E1 / E2 / E1+E2 / E3, SF layers on E3), as PNGs."""
    import pandas as pd
    from matplotlib.figure import Figure

    env1 = trained(out / "env1" / "sfodnav-s0", SFODNavConfig(world="env1"), a, 0)
    enc = load_sfodnav(env1).encoder
    every = max(1, a.sf_iterations // 10)
    runs = {
        "X1 (trained)": ("X1", "X2", None),
        "X2 from X1's SF layers": ("X2", None, "x1"),
        "X2 from scratch": ("X2", None, None),
    }
    fig = Figure(figsize=(6, 4), dpi=100)
    ax = fig.subplots()
    lines = ["", "Fig. 4 analogue (env 1's SF-ODNav encoder fixed; held-out renders): final OSR %"]
    for label, (world, other, init) in runs.items():
        cfg = SFODNavConfig(world=world)
        name = {"X1 (trained)": "x1", "X2 from X1's SF layers": "x2-pretrained", "X2 from scratch": "x2-scratch"}[label]
        folder = out / "fig4" / name
        if not (folder / "COMPLETE").is_file():
            train_sfodnav(
                cfg,
                folder,
                sf_iterations=a.sf_iterations,
                seed=0,
                threads=a.threads,
                quiet=a.quiet,
                encoder_from=env1,
                sf_from=(out / "fig4" / init) if init else None,
                evaluate=curve_evaluation(world, other, enc, cfg, HELD_OUT),
                eval_every=every,
            )
        log = pd.read_csv(folder / "sf" / "log.csv").dropna(subset=["osr"])
        ax.plot(log["iteration"], 100 * log["osr"], marker="o", label=f"{label}: OSR on {world}")
        lines.append(
            f"- {label}: OSR on {world} {100 * log['osr'].iloc[-1]:.2f}"
            + (f", zero-shot on {other} {100 * log['osr_transfer'].iloc[-1]:.2f}" if other else "")
        )
        if other:
            ax.plot(
                log["iteration"], 100 * log["osr_transfer"], marker="s", ls="--", label=f"{label}: zero-shot {other}"
            )
    ax.set_xlabel("SF updates")
    ax.set_ylabel("OSR %")
    ax.legend(fontsize=7)
    ax.set_title("X1 -> X2 transfer (SF-ODNav Fig. 4 analogue)", fontsize=9)
    fig.savefig(out / "fig4.png", bbox_inches="tight")
    fig = Figure(figsize=(6, 4), dpi=100)
    ax = fig.subplots()
    lines += ["", "Fig. 5 analogue (SF layers on E3, held-out renders): final OSR %"]
    for label, worlds in (("E1", ("env1",)), ("E2", ("E2",)), ("E1+E2", ("env1", "E2")), ("E3", ("E3",))):
        folder = out / "fig5" / label.replace("+", "_")
        cfg = SFODNavConfig(world="E3", encoder_worlds=worlds)
        if not (folder / "COMPLETE").is_file():
            kw: dict[str, Any] = {"encoder_from": env1} if worlds == ("env1",) else {}
            train_sfodnav(
                cfg,
                folder,
                encoder_iterations=a.encoder_iterations,
                sf_iterations=a.sf_iterations,
                seed=0,
                threads=a.threads,
                quiet=a.quiet,
                eval_every=every,
                **kw,
                evaluate=None,
            )
        final = evaluated(folder, "E3", cfg, np.arange(1))["held_out"]
        lines.append(f"- encoder from {label}: OSR {100 * final['osr']:.2f}, PR {final['pr']:.3f}")
        ax.bar(label, 100 * final["osr"])
    ax.set_ylabel("OSR % on E3")
    ax.set_title("Encoders from other worlds, SF layers on E3 (SF-ODNav Fig. 5 analogue)", fontsize=9)
    fig.savefig(out / "fig5.png", bbox_inches="tight")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/sfodnav")
    p.add_argument("--worlds", nargs="+", default=["env1", "env2"])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--encoder-iterations", type=int, default=600)
    p.add_argument("--sf-iterations", type=int, default=2000)
    p.add_argument("--dqn-goals", type=int, default=20, help="goals of the per-goal DQN sample (default 20)")
    p.add_argument("--dqn-iterations", type=int, default=400, help="DQN updates per goal (default 400)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--probe", nargs="+", metavar="RUN", help="only print the encoder probe of these trained runs")
    a = p.parse_args()
    if a.probe:
        print("\n".join(probe(a.probe)))
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = table_one(a, out) + diagnostics(a, out)
    if not a.no_figures:
        lines += figures(a, out)
    text = "\n".join(lines)
    (out / "tables.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
