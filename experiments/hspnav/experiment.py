"""HSPNav's Tables I-II analogue: HSPNav and −GSP on the 687 test episodes, against the explorers."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from runner import Experiment, Row

SUBGOAL = ("--actions", "subgoal", "--local-map", "64")

EXPERIMENT = Experiment(
    system="hspnav",
    title="HSPNav (objectnav test houses, 687 episodes, 3 seeds)",
    train=(),  # kgnav train hspnav's defaults: 3000 updates
    rows={"full": Row((), SUBGOAL), "no-gsp": Row(("--no-gsp",), SUBGOAL)},
    reference="full",
    seeds=(0, 1, 2),
    evaluate=("--env", "objectnav", "--episodes", "687", "--workers", "2", "--quiet"),
    eval_seed=1000,  # kgnav.systems.hspnav.evaluate.TEST_SEED: houses no training seed reaches
    baselines={
        "always-stop": ("--planner", "stop", *SUBGOAL),
        "random-subgoals": ("--planner", "random", *SUBGOAL),
        "frontier": ("--planner", "frontier"),
        "knowledge": ("--planner", "knowledge"),
    },
    metrics=("sr", "spl"),
    snapshot_every=500,  # the learning curve: SR on 50 episodes of the run's own training houses
    curve=("--env", "objectnav", "--episodes", "50", "--quiet"),  # with each row's --actions subgoal
)
