"""HSPNav's tiny task: four episodes of objectnav seed 0 whose goal is about a metre from the start.

The learner is the system's: 250 updates regressing the Q-map on the teacher's values (``"distill"``: its
ranking of the pixels, :func:`~kgnav.systems.hspnav.losses.rank_loss`), then Double DQN with the
teacher's ranking kept as DQfD's supervised term (``imitation``); −GSP, true labels, M = 32, d = 16. The
greedy Q-map policy must then reach the goal on ≥ 90 % of the four episodes, without ``recover``; and
≥ 90 % of the training episodes that ended in a stop must have stored it in the replay as a terminal
transition (``log.csv``'s ``stops_stored``). The distilled ranking and the stop check solve the task
without the +10 of eq. 2 reaching a TD target, so without the second half the probe passed with issue
40's first defect put back (stops never stored): it must fail then, and it does.
Measured over training seeds 0-2: 4 of 4 each (the advantage form of the teacher's loss, the default
before, reached 1 of 4 and Double DQN alone none).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems import Probe, Verdict

__all__ = ["EPISODES", "probe", "tiny_run"]

EPISODES = (133, 66, 216, 141)
"""The four episodes of ``ObjectNavTasks(seed=0, episodes=300)`` with the shortest paths (1.06-1.18 m)."""
MAX_STEPS = 16


def _run(**kw: Any) -> Any:
    from kgnav.systems.hspnav.learner import HSPNavRun
    from kgnav.systems.hspnav.model import HSPNavConfig

    model = HSPNavConfig(map_size=32, dim=16, gsp=kw.pop("gsp", False), map_blocks=0)
    base: dict[str, Any] = {
        "envs": 4,
        "episodes": 300,
        "warmup": 32,
        "batch": 32,
        "replay": 2000,
        "max_steps": MAX_STEPS,
        "category_houses": 4,
        "gt_semantics": True,
        "subset": EPISODES,
        "lr": 3e-3,
        "target_every": 25,
        "teacher": 250,
        "teacher_target": "distill",
        "imitation": 1.0,
        "eps_start": 0.1,  # after the teacher: the policy already heads for the goal
    }
    return HSPNavRun(model=model, **{**base, **kw})


def _solve(folder: Path) -> Verdict:
    import pandas as pd

    from kgnav.eval.runner import RunSpec, run
    from kgnav.systems.hspnav.learner import train_hspnav

    train_hspnav(_run(), folder, iterations=300, quiet=True, threads=1)
    env = {"seed": 0, "episodes": 300, "max_steps": MAX_STEPS, "actions": "subgoal", "local_map": 32}
    result = run(RunSpec("objectnav", "hspnav", env, {"checkpoint": str(folder)}), episodes=list(EPISODES))
    sr = float(result.summary["sr"])
    stored = float(pd.read_csv(folder / "log.csv")["stops_stored"].dropna().iloc[-1])
    what = f"the smaller of greedy success on the {len(EPISODES)} training episodes ({sr:.3g})"
    return Verdict(f"{what} and the share of training stops stored terminal ({stored:.3g})", min(sr, stored), 0.9)


def _learners() -> list[tuple[str, Any, int]]:
    from kgnav.systems.hspnav.learner import HSPNavLearner

    out = []
    for gsp in (True, False):  # all 300 episodes: graphs with nodes of several neighbours (attention's keys)
        run = _run(gsp=gsp, envs=2, warmup=8, batch=8, replay=64, subset=None, teacher=12)  # both stages
        out.append(("full" if gsp else "no-gsp", HSPNavLearner(run, "cpu", 48, 0), 48))
    return out


def probe() -> Probe:
    """See the module docstring: 250 teacher and 50 Double DQN updates on the four episodes."""
    return Probe(
        "4 near-goal objectnav episodes, M = 32, d = 16, 250 teacher + 50 Double DQN updates", _solve, _learners
    )


def tiny_run(folder: Path) -> str:
    """Three updates of a tiny HSPNav on two episodes (the contract meta test's checkpoint)."""
    from kgnav.systems.hspnav.learner import HSPNavRun, train_hspnav
    from kgnav.systems.hspnav.model import HSPNavConfig

    run = HSPNavRun(
        model=HSPNavConfig(map_size=32, dim=16),
        envs=1,
        episodes=2,
        warmup=2,
        batch=2,
        replay=10,
        max_steps=4,
        category_houses=2,
        gt_semantics=True,
    )
    train_hspnav(run, folder, iterations=3, quiet=True)
    return str(folder)
