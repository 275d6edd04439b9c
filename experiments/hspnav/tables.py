"""HSPNav's Tables I-II analogue on unseen procedural houses, from scratch, on CPU.

Per seed, HSPNav and HSPNav−GSP are trained with the same budget (``--iterations`` Double DQN updates of
4 episodes stepped once each; noisy segmentation) on that seed's training houses; then every method of
Table I runs on the same test set (:mod:`kgnav.systems.hspnav.evaluate`: ``--episodes`` episodes, 687 by default, in
houses no training seed reaches, with the paper's goal mix): random sub-goals, the frontier explorer, the
knowledge-led frontier explorer, −GSP and HSPNav, with noisy semantics; Table II adds −GSP and HSPNav
evaluated on true labels (+GT). The baselines run with the first ``--baseline-seeds`` seeds (reset seeds
of the episodes; the random baseline reads seed s's run for its 40 map categories). Finished runs,
results and parts of results (``--chunk`` episodes each) are reused, so the command resumes; a network is
trained only while a result that reads it is missing, and each result records its network's weights
(SHA-256), so results kept from an earlier machine can be checked against a network trained again.

Run: ``python experiments/hspnav/tables.py --out runs/hspnav_tables [--seeds 3] [--iterations 3000]
[--episodes 687] [--baseline-seeds 3] [--jobs 2]``; ``--stage table`` prints the tables of what is there,
then the paired tests behind them (McNemar's exact on shared episodes) and each learned result's stops.
``--teacher N`` trains each network with ``kgnav train hspnav --teacher N`` (its Q-map regressed on
the privileged teacher's values for the first N updates, then Double DQN).
``--split val`` evaluates on the validation houses instead (for choosing a setup; ``results_val/``),
``--recover`` lets the learned agents skip directions that got nowhere, and ``--probe RUN...`` prints
whether trained policies head for a goal they see (:func:`probe`).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ITERATIONS = 3000
"""Updates per training run (the same for both variants and every seed)."""
VARIANTS = ("no-gsp", "full")
RESULTS = {"test": "results", "val": "results_val"}
"""Each split's results folder under ``--out``."""


def run_folder(out: Path, variant: str, seed: int) -> Path:
    """The training run of ``variant`` at ``seed``."""
    return out / f"{variant}_noisy_s{seed}"


def trained(folder: Path, iterations: int) -> bool:
    """Whether ``folder`` holds a run that reached ``iterations`` updates."""
    log = folder / "log.csv"
    if not (folder / "COMPLETE").is_file() or not log.is_file():
        return False
    last = log.read_text().strip().splitlines()[-1].split(",")[0]
    return last.isdigit() and int(last) >= iterations


def result_file(out: Path, method: str, gt: bool, seed: int, split: str = "test") -> Path:
    """Where one evaluation's records go (``results/``; the validation split's in ``results_val/``)."""
    return out / RESULTS[split] / f"{method}{'_gt' if gt else ''}_s{seed}.json"


def evaluate_one(
    out: Path,
    method: str,
    gt: bool,
    seed: int,
    episodes: int,
    chunk: int = 50,
    split: str = "test",
    recover: bool = False,
    from_end: bool = False,
) -> None:
    """Evaluate one method (in this process) unless its result exists.

    The test set runs ``chunk`` episodes at a time, each chunk's records kept in ``results/parts/`` as it
    finishes, so an interrupted evaluation resumes at its first missing chunk. A process claims a part
    before running it (a ``.claim`` file with its pid; a dead process's claim is taken over), so several
    processes can share one evaluation: each runs the parts nobody holds (``from_end``: from the last one),
    then waits for the others' before writing the result.
    """
    from kgnav.systems.hspnav.evaluate import evaluate_method, write_records

    target = result_file(out, method, gt, seed, split)
    if target.is_file():
        return
    run = run_folder(out, "full" if method == "random" else method, seed)
    checkpoint = run if method in ("random", *VARIANTS) else None
    if checkpoint is not None:
        check_network(out, run)
    spans = [(start, min(start + chunk, episodes)) for start in range(0, episodes, chunk)]
    parts = {span: target.parent / "parts" / target.stem / f"{span[0]:04d}-{span[1]:04d}.json" for span in spans}
    while True:
        missing = [span for span in (reversed(spans) if from_end else spans) if not parts[span].is_file()]
        if not missing:
            break
        mine = next((span for span in missing if _claim(parts[span])), None)
        if mine is None:  # every missing part is being run by another process
            time.sleep(5.0)
            continue
        start, stop = mine
        t0 = time.perf_counter()
        try:
            recs = evaluate_method(
                method,
                episodes,
                gt=gt,
                checkpoint=checkpoint,
                seed=seed,
                quiet=True,
                indices=range(start, stop),
                split=split,
                recover=recover,
            )
            write_records(parts[mine], method, recs, seconds=round(time.perf_counter() - t0, 1))
        finally:
            parts[mine].with_suffix(".claim").unlink(missing_ok=True)
        print(f"{target.stem}: episodes {start}-{stop - 1} in {time.perf_counter() - t0:.0f} s", flush=True)
    records: list[dict[str, object]] = []
    seconds = 0.0
    for span in spans:
        done = json.loads(parts[span].read_text())
        records += done["records"]
        seconds += float(done["seconds"])
    weights = None if checkpoint is None else weights_sha256(run)
    for other in sorted(target.parent.glob("*.json")):  # the other results read from the same run
        meta = json.loads(other.read_text())
        if (
            weights
            and Path(meta.get("checkpoint") or "").name == run.name
            and meta.get("weights") not in (None, weights)
        ):
            print(
                f"warning: {other.name} came from other weights of {run} (retrained on another machine?): "
                f"its rows and {target.name}'s are not one network's",
                flush=True,
            )
    write_records(
        target,
        method,
        records,
        gt=gt,
        seed=seed,
        checkpoint=None if checkpoint is None else shown(run),
        weights=weights,
        seconds=round(seconds, 1),
    )
    print(f"evaluated {target.name} in {seconds:.0f} s", flush=True)


def shown(run: Path) -> str:
    """How a result names its network: relative to the repository when the run lies in it, else absolute.

    The command runs from ``experiments/hspnav/``, so a path as given would read differently from the repository
    root; results kept in the repository all name their network from there (only the name is compared).
    """
    repository = Path(__file__).resolve().parents[2]
    where = run.resolve()
    return where.relative_to(repository).as_posix() if where.is_relative_to(repository) else str(where)


def _needs(method: str, seed: int, baseline_seeds: int) -> str | None:
    """The trained variant an evaluation of ``method`` at ``seed`` reads (random: the full run's categories)."""
    if method in VARIANTS:
        return method
    return "full" if method == "random" and seed < baseline_seeds else None


def check_network(out: Path, run: Path) -> None:
    """Refuse to add to results of ``run`` made by other weights (``out/networks.json``); record new ones.

    Results and parts kept from an earlier machine name their network's SHA-256 there: a network trained
    again elsewhere may differ in its last bits, and one evaluation must not mix two networks' episodes.
    """
    book = out / "networks.json"
    known = json.loads(book.read_text()) if book.is_file() else {}
    sha = weights_sha256(run)
    held = known.get(run.name, {}).get("weights_sha256")
    if held is None:
        known.setdefault(run.name, {})["weights_sha256"] = sha
        tmp = book.with_name(f".{book.name}.tmp")
        tmp.write_text(json.dumps(known, indent=1) + "\n")
        tmp.replace(book)
    elif held != sha:
        raise SystemExit(
            f"{run}: weights {sha[:12]}… but {book} holds {held[:12]}… for {run.name}: the kept "
            f"results came from another network (train it on the machine that made them, or "
            f"move {run.name}'s results and parts away to start it again)"
        )


def weights_sha256(run: Path) -> str:
    """SHA-256 of a run's trained weights (every tensor's bytes, by name): which network a result came from."""
    import hashlib

    from kgnav.nn.checkpoint import read_weights

    model, _ = read_weights(run, what="HSPNav model", allow_partial=True)
    digest = hashlib.sha256()
    for name in sorted(model):
        digest.update(name.encode())
        digest.update(model[name].cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def _claim(part: Path) -> bool:
    """Whether this process now holds ``part`` (free, or held by a process that is gone)."""
    import os

    claim = part.with_suffix(".claim")
    claim.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                holder = int(claim.read_text() or "0")
                os.kill(holder, 0)  # alive: leave it
                return False
            except (ValueError, ProcessLookupError, FileNotFoundError):
                claim.unlink(missing_ok=True)  # a stale claim (or one just released): try again
                continue
            except PermissionError:
                return False
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        return not part.is_file()  # finished while we looked
    return False


def probe(
    folder: Path, episodes: int = 20, max_steps: int = 500, recover: bool = False, random: bool = False
) -> dict[str, float]:
    """Whether a trained policy heads for the goal it can see: greedy steps on the validation split.

    Over ``episodes`` validation episodes (never the test houses), at every step whose local map shows a
    cell of the goal's category, the angle between the chosen sub-goal pixel and the nearest such cell (both
    from the robot's centre pixel): ``toward`` is the share within 45° (uniform pixels: about 25 %), with the
    share of those steps that shortened the geodesic distance to the goal region (``closer``; over all
    steps: ``closer_all``) and that moved less than 0.125 m (``blocked``, the env's collision rule).
    ``steps``: all greedy steps; ``visible``: the share of them with the goal on the local map;
    ``teacher``: the share of all steps whose pixel lies within 45° of the privileged teacher's best one
    (:func:`~kgnav.envs.objectnav_teacher.subgoal_teacher_action`; uniform pixels: about 25 %).
    ``recover``: choose as the agent with ``recover=True`` does (:class:`BlockedDirections`); ``random``:
    uniform pixels instead (the run gives only the categories), the reference for every share.
    """
    import numpy as np
    import torch

    from kgnav.envs.objectnav import make_objectnav
    from kgnav.envs.objectnav_teacher import subgoal_teacher_action
    from kgnav.envs.segmentation import SegmentationNoise
    from kgnav.graph.semantic_map import pixel_offset
    from kgnav.systems.hspnav.agent import load_hspnav
    from kgnav.systems.hspnav.evaluate import VALIDATION_SEED
    from kgnav.systems.hspnav.perception import (
        BLOCKED_STEP,
        BlockedDirections,
        HSPNavPerception,
        batch_states,
        hspnav_knowledge,
        masked_q,
        random_subgoal,
    )

    net, config, _, categories = load_hspnav(folder)
    m = config.map_size
    env = make_objectnav(
        seed=VALIDATION_SEED,
        episodes=episodes,
        goals="paper",
        max_steps=max_steps,
        noise=SegmentationNoise(),
        actions="subgoal",
        local_map=m,
    )
    relations, encoding = hspnav_knowledge()
    seen = HSPNavPerception(
        categories, env.vocabulary.labels, m, relations=relations, encoding=encoding, camera=env.camera, gsp=config.gsp
    )
    offsets = np.stack(pixel_offset(*np.divmod(np.arange(m * m), m), m), axis=1)  # (ahead, right) per pixel
    steps = visible = toward = closer = closer_all = blocked = agree = 0
    skip = BlockedDirections(m)
    rng = np.random.default_rng(0)
    for i in range(episodes):
        obs, info = env.reset(seed=i, options={"episode": i})
        seen.reset(tuple(float(v) for v in obs["pose"]), int(obs["goal"]))  # type: ignore[arg-type]
        state, distance = seen.observe(obs), float(info["distance"])
        skip.reset()
        for _ in range(max_steps):
            if state.goal_seen:
                break
            if random:
                action = random_subgoal(rng, m)
            else:
                with torch.no_grad():
                    q = masked_q(net(**batch_states([state], config.classes, "cpu")), m)[0]
                pose = (float(obs["pose"][0]), float(obs["pose"][1]), float(obs["pose"][2]))
                action = skip.choose(q, pose) if recover else int(q.argmax())
            cells = offsets[np.flatnonzero(state.local.ravel() == seen.goal_ids[seen.goal])]
            best = offsets[subgoal_teacher_action(env)]
            obs, _, term, trunc, info = env.step(action)
            steps += 1
            move = offsets[action]
            agree += _cosine(best, move) > math.cos(math.pi / 4)
            if len(cells):
                visible += 1
                toward += _cosine(cells[np.argmin(np.hypot(*cells.T))], move) > math.cos(math.pi / 4)
                closer += float(info["distance"]) < distance
                blocked += float(info["moved"]) < BLOCKED_STEP
            closer_all += float(info["distance"]) < distance
            distance = float(info["distance"])
            state = seen.observe(obs)
            if term or trunc:
                break
    return {
        "episodes": episodes,
        "steps": steps,
        "visible": 100 * visible / max(1, steps),
        "toward": 100 * toward / max(1, visible),
        "closer": 100 * closer / max(1, visible),
        "blocked": 100 * blocked / max(1, visible),
        "closer_all": 100 * closer_all / max(1, steps),
        "teacher": 100 * agree / max(1, steps),
    }


def _cosine(a: Any, b: Any) -> float:
    """The cosine of the angle between two (ahead, right) offsets."""
    return float(a @ b) / max(1e-9, float(math.hypot(*a) * math.hypot(*b)))


def _queue(jobs: list[tuple[str, list[str]]], parallel: int, out: Path) -> None:
    """Run ``(name, argv)`` jobs, ``parallel`` at once, each one's output in ``out/logs/<name>.log``."""
    running: list[subprocess.Popen[bytes]] = []
    while jobs or running:
        running = [r for r in running if r.poll() is None]
        while jobs and len(running) < parallel:
            name, cmd = jobs.pop(0)
            log = (out / "logs" / f"{name}.log").open("w")
            running.append(subprocess.Popen([sys.executable, *cmd], stdout=log, stderr=subprocess.STDOUT))
        time.sleep(5)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/hspnav_tables")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--iterations", type=int, default=ITERATIONS)
    p.add_argument("--episodes", type=int, default=687, help="test episodes per method (the paper's 687)")
    p.add_argument("--baseline-seeds", type=int, help="seeds the baselines run with (default: --seeds)")
    p.add_argument("--jobs", type=int, default=2, help="processes at once (each one torch thread)")
    p.add_argument("--chunk", type=int, default=50, help="test episodes per saved part of an evaluation")
    p.add_argument("--minutes", type=float, default=60.0, help="wall-clock cap per training run")
    p.add_argument(
        "--teacher",
        type=int,
        default=0,
        metavar="N",
        help="train with `kgnav train hspnav --teacher N` (the Q-map regressed on the teacher first)",
    )
    p.add_argument("--eps-start", type=float, default=1.0, help="Double DQN's first ε (kgnav train hspnav's)")
    p.add_argument("--stage", choices=("all", "train", "eval", "table"), default="all")
    p.add_argument(
        "--split",
        choices=tuple(RESULTS),
        default="test",
        help="the test houses, or the validation houses (for choosing a setup; results_val/)",
    )
    p.add_argument(
        "--recover",
        action="store_true",
        help="learned policies skip directions that just got nowhere (BlockedDirections)",
    )
    p.add_argument("--probe", nargs="+", metavar="RUN", help="print probe() of these trained runs, then exit")
    p.add_argument("--probe-episodes", type=int, default=20, help="validation episodes per --probe run")
    p.add_argument("--probe-random", action="store_true", help="probe uniform sub-goals (the runs' categories)")
    p.add_argument(
        "--from-end",
        action="store_true",
        help="with --eval-one: run the unclaimed parts from the last (a second process on one evaluation)",
    )
    p.add_argument("--eval-one", nargs=3, metavar=("METHOD", "GT", "SEED"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    out = Path(args.out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    if args.probe:
        for folder in args.probe:
            result = probe(Path(folder), args.probe_episodes, recover=args.recover, random=args.probe_random)
            print(
                json.dumps({"run": folder, "recover": args.recover, "random": args.probe_random, **result}), flush=True
            )
        return 0
    if args.eval_one:
        import torch

        torch.set_num_threads(1)
        method, gt, seed = args.eval_one
        evaluate_one(
            out, method, gt == "gt", int(seed), args.episodes, args.chunk, args.split, args.recover, args.from_end
        )
        return 0
    base = args.seeds if args.baseline_seeds is None else args.baseline_seeds
    me = [
        __file__,
        "--out",
        str(out),
        "--episodes",
        str(args.episodes),
        "--chunk",
        str(args.chunk),
        "--split",
        args.split,
        *(["--recover"] if args.recover else []),
        "--eval-one",
    ]
    pairs = [*((m, "noisy") for m in ("random", "frontier", "knowledge", *VARIANTS)), *((v, "gt") for v in VARIANTS)]
    for s in range(args.seeds):  # seed by seed, so that an interrupted command leaves whole seeds
        if args.stage in ("all", "train"):
            train = [
                (
                    f"train-{v}-s{s}",
                    [
                        "-m",
                        "kgnav.cli",
                        "train",
                        "hspnav",
                        "--gsp" if v == "full" else "--no-gsp",
                        "--iterations",
                        str(args.iterations),
                        "--minutes",
                        str(args.minutes),
                        "--seed",
                        str(s),
                        "--threads",
                        "1",
                        "--quiet",
                        "--teacher",
                        str(args.teacher),
                        "--eps-start",
                        str(args.eps_start),
                        "--out",
                        str(run_folder(out, v, s)),
                    ],
                )
                for v in VARIANTS
                if not trained(run_folder(out, v, s), args.iterations)
                and any(
                    not result_file(out, m, g == "gt", s, args.split).is_file()
                    for m, g in pairs
                    if _needs(m, s, base) == v
                )
            ]
            _queue(train, args.jobs, out)
        if args.stage in ("all", "eval"):
            evals = [
                (f"eval-{m}-{g}-s{s}", [*me, m, g, str(s)])
                for m, g in pairs
                if (m in VARIANTS or s < base) and not result_file(out, m, g == "gt", s, args.split).is_file()
            ]
            _queue(evals, args.jobs, out)
    from kgnav.systems.hspnav.evaluate import paired_tests, results_tables

    text = results_tables(out, RESULTS[args.split]) + "\n\n" + paired_tests(out, RESULTS[args.split])
    (out / f"{'tables' if args.split == 'test' else 'tables_val'}.txt").write_text(text + "\n")
    print(text)
    counts = {
        f.stem: len(json.loads(f.read_text())["records"]) for f in sorted((out / RESULTS[args.split]).glob("*.json"))
    }
    print(f"\nepisodes per result: {counts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
