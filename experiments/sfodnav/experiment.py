"""SF-ODNav's Table I analogue on env1: the method and its ablations, in held-out appearances."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from runner import Experiment

VARIANTS = ("sfodnav", "no-recon", "no-siamese", "no-contrastive", "no-multistep", "no-perturbation", "dsfn")

EXPERIMENT = Experiment(
    system="sfodnav",
    title="SF-ODNav Table I (env1, held-out appearance seed 1000, 3 seeds)",
    train=("--world", "env1"),  # kgnav train sfodnav's defaults: 500 encoder + 1500 SF updates
    rows={v: ("--variant", v) for v in VARIANTS},
    reference="sfodnav",
    seeds=(0, 1, 2),
    evaluate=("--env", "grid", "--world", "env1", "--appearance-seed", "1000", "--episodes", "500", "--quiet"),
    eval_seed=0,  # the same (start, goal) pairs for every row and seed
    baselines={"stay": ("--planner", "stop"), "random": ("--planner", "random"), "oracle": ("--planner", "oracle")},
    metrics=("sr", "sr_far", "path_ratio"),  # SR over all pairs, over starts outside the goal's 3 cells, PR
    snapshot_every=250,  # the learning curve: SR on 200 pairs in the training renders every 250 SF updates
    curve=("--env", "grid", "--world", "env1", "--episodes", "200", "--quiet"),
    curve_seed=1,
)
