"""AKCR-AH's ablations on ASKNAV val_unseen (Fig. 5 analogue), against the assistant alone and the explorers."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from runner import Experiment, Row

ASK = ("--actions", "local", "--wrapper", "assistant")
LOCAL = ("--actions", "local")
LOCKSTEP = ("--lockstep", "32")  # a learned row decides for 32 episodes in one forward a step

EXPERIMENT = Experiment(
    system="akcr",
    title="AKCR-AH with greedy rollouts and the revisit features: AK, NK (ASKNAV val_unseen, 1,000 episodes, 5 seeds)",
    # kgnav train akcr's defaults: 200 updates of 32 episodes at Adam 5e-4, the routed knowledge path, greedy
    # rollouts, the revisit features
    train=(),
    rows={
        # each row is also read against its floor: the assistant helping a random walker
        "AK": Row(("--variant", "AK"), (*ASK, *LOCKSTEP), against="assistant-alone"),
        "NK": Row(("--variant", "NK"), (*ASK, *LOCKSTEP), against="assistant-alone"),
        # the rows that never ask train and run without the assistant, read against frontier exploration
        # (not run at the greedy rollouts yet: their table at the sampled ones is in README.md)
        # "NQ": Row(("--variant", "NQ"), (*LOCAL, *LOCKSTEP), against="frontier"),
        # "NQK": Row(("--variant", "NQK"), (*LOCAL, *LOCKSTEP), against="frontier"),
        # VNLA-Direct (--variant vnla-direct, with the assistant) is not run on the routed path yet
        # the policies trained with the assistant, run without it, read against frontier exploration
        "AK (no help)": Row(evaluate=(*LOCAL, *LOCKSTEP), of="AK", against="frontier"),
        "NK (no help)": Row(evaluate=(*LOCAL, *LOCKSTEP), of="NK", against="frontier"),
    },
    reference="AK",
    seeds=(0, 1, 2, 3, 4),
    evaluate=("--env", "asknav", "--split", "val_unseen", "--episodes", "1000", "--quiet"),
    eval_seed=0,  # the house seed the runs trained with: val_unseen's houses
    baselines={
        "always-stop": ("--planner", "stop", *LOCAL),
        "random": ("--planner", "random", *LOCAL),
        "assistant-alone": ("--planner", "random", *ASK),
        "frontier": ("--planner", "frontier"),
        "knowledge": ("--planner", "knowledge"),
        # the same planners on the learned rows' walking budget: a global move costs one step per hop
        # walked, as the local layout's 25 steps allow 25 hops (or 24 and a stop)
        "frontier (25 hops)": ("--planner", "frontier", "--max-hops", "25"),
        "knowledge (25 hops)": ("--planner", "knowledge", "--max-hops", "25"),
        "knowledge+assistant": ("--planner", "knowledge", "--wrapper", "assistant"),
    },
    metrics=("sr", "rsr", "spl"),
    # the learning curve: SR every 50 updates on 100 val_seen episodes, new episodes in the training houses
    # (a held-out slice of the training distribution, not the table's split)
    snapshot_every=50,
    curve=("--env", "asknav", "--split", "val_seen", "--episodes", "100", "--quiet"),  # with each row's options
    curve_seed=0,  # the house seed the runs trained with
    notes=(
        "A row that asks is read against assistant-alone: the success the assistant's steps give a random walker.",
        "A row '(no help)' is the same runs without the assistant at evaluation, read against frontier.",
    ),
)
