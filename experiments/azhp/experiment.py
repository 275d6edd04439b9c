"""AZHP's Table 4 on REVERIE val_unseen: the five variants over three seeds, against the non-learned planners."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from runner import Experiment

EXPERIMENT = Experiment(
    system="azhp",
    title="AZHP Table 4 (REVERIE val_unseen, 3 seeds)",
    train=("--env", "reverie"),  # kgnav train azhp's defaults: 400 pre-training + 200 fine-tuning updates
    rows={
        "base": ("--variant", "base"),
        "heuristic": ("--variant", "heuristic"),
        "ssm": ("--variant", "ssm"),
        "szp": ("--variant", "szp"),
        "full": ("--variant", "full"),
    },
    reference="base",
    seeds=(0, 1, 2),
    evaluate=("--env", "reverie", "--split", "val_unseen", "--workers", "2", "--quiet"),
    baselines={p: ("--planner", p) for p in ("stop", "random", "frontier", "knowledge")},
    metrics=("sr", "spl", "rgs"),
    # the learning curve: SR every 50 updates on 200 val_seen episodes, the training scans with instructions
    # never trained on (a held-out slice of the training distribution, not the table's split)
    snapshot_every=50,
    curve=("--env", "reverie", "--split", "val_seen", "--episodes", "200", "--workers", "2", "--quiet"),
)
