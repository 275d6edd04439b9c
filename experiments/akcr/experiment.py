"""AKCR-AH's ablations on ASKNAV val_unseen (Fig. 5 analogue), against the assistant alone and the explorers."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from runner import Experiment, Row

ASK = ("--actions", "local", "--wrapper", "assistant")
LOCAL = ("--actions", "local")

EXPERIMENT = Experiment(
    system="akcr",
    title="AKCR-AH ablations (ASKNAV val_unseen, 1,000 episodes, 2 seeds)",
    train=(),  # kgnav train akcr's defaults: 400 updates of 32 episodes
    rows={
        "AK": Row(("--variant", "AK"), ASK),
        "NQ": Row(("--variant", "NQ"), LOCAL),
        "NK": Row(("--variant", "NK"), ASK),
        "NQK": Row(("--variant", "NQK"), LOCAL),
        "vnla-direct": Row(("--variant", "vnla-direct"), ASK),
    },
    reference="AK",
    seeds=(0, 1),
    evaluate=("--env", "asknav", "--split", "val_unseen", "--episodes", "1000", "--quiet"),
    eval_seed=0,  # the house seed the runs trained with: val_unseen's houses
    baselines={
        "always-stop": ("--planner", "stop", *LOCAL),
        "random": ("--planner", "random", *LOCAL),
        "assistant-alone": ("--planner", "random", *ASK),
        "frontier": ("--planner", "frontier"),
        "knowledge": ("--planner", "knowledge"),
        "knowledge+assistant": ("--planner", "knowledge", "--wrapper", "assistant"),
    },
    metrics=("sr", "rsr", "spl"),
    # the learning curve: SR every 50 updates on 200 val_seen episodes, new episodes in the training houses
    # (a held-out slice of the training distribution, not the table's split)
    snapshot_every=50,
    curve=("--env", "asknav", "--split", "val_seen", "--episodes", "200", "--quiet"),  # with each row's options
    curve_seed=0,  # the house seed the runs trained with
    notes=("A row that asks is read against assistant-alone: the success the assistant's steps give a random walker.",),
)
