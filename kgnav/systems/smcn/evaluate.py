"""The completion network's evaluation: a trained run on held-out houses against the floor and nearest-label fills."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.envs.completion import CompletionCategories, completion_samples, fill_unknown
from kgnav.envs.objectnav_tasks import ObjectNavTasks
from kgnav.errors import ConfigError
from kgnav.metrics import confusion, segmentation_scores
from kgnav.nn.checkpoint import read_run
from kgnav.systems.smcn.learner import SMCNRun
from kgnav.systems.smcn.model import SMCN, SMCNConfig, one_hot_map

__all__ = ["completion_table", "load_smcn"]


def load_smcn(
    out: str | Path, device: str = "cpu", allow_partial: bool = False
) -> tuple[SMCN, CompletionCategories, SMCNRun]:
    """The trained network of a run folder, its categories and its run."""
    saved = read_run(out, what="completion model", device=device, system="smcn", allow_partial=allow_partial)
    learner = saved.get("run", {}).get("learner", {})
    if "categories" not in learner or "data_seed" not in learner.get("run", {}):
        raise ConfigError("checkpoint", str(out), fix="a run folder of `kgnav train smcn`")
    run_fields = dict(learner["run"])
    run = SMCNRun(model=SMCNConfig(**learner["model"]), **run_fields)
    net = SMCN(run.model).to(device)
    net.load_state_dict(saved["model"])
    net.eval()
    classes = ObjectNavTasks(seed=run.data_seed).classes  # the house vocabulary; no house is drawn
    return net, CompletionCategories.from_names(learner["categories"], classes), run


def completion_table(
    out: str | Path,
    test_houses: int = 40,
    device: str = "cpu",
    batch: int = 32,
    quiet: bool = True,
    allow_partial: bool = False,
) -> dict[str, Any]:
    """SMCN against the "floor" and "nearest" fills on held-out houses; written to ``out/table.json``."""
    net, categories, run = load_smcn(out, device, allow_partial)
    tasks = ObjectNavTasks(seed=run.test_seed)
    inputs, targets = completion_samples(
        tasks, range(test_houses), categories, walks=run.walks, steps=run.steps, seed=run.test_seed, quiet=quiet
    )
    k, unknown = run.model.classes, categories.unknown
    preds = {
        "observed + floor": fill_unknown(inputs, unknown, "floor"),
        "nearest-label fill": fill_unknown(inputs, unknown, "nearest"),
    }
    out_pred = np.empty_like(inputs)
    with torch.no_grad():
        for s in range(0, len(inputs), batch):
            x = one_hot_map(torch.from_numpy(inputs[s : s + batch]).to(device), unknown)
            out_pred[s : s + batch] = net(x).argmax(1).cpu().numpy().astype(np.uint8)
    observed = inputs != unknown
    out_pred[observed] = inputs[observed]  # the network completes; what was seen stays
    preds = {f"SMCN (width {run.model.width})": out_pred, **preds}
    rows = []
    for name, pred in preds.items():
        hidden = segmentation_scores(confusion(pred, targets, k, mask=~observed))
        every = segmentation_scores(confusion(pred, targets, k))
        rows.append(
            {
                "method": name,
                "unobserved_acc": hidden["accuracy"],
                "unobserved_miou": hidden["miou"],
                "all_acc": every["accuracy"],
                "all_miou": every["miou"],
                "iou": hidden["iou"],
            }
        )
    table = {
        "test_houses": test_houses,
        "test_seed": run.test_seed,
        "samples": len(inputs),
        "observed_fraction": float(observed.mean()),
        "categories": list(categories.names),
        "rows": rows,
    }
    Path(out, "table.json").write_text(json.dumps(table, indent=2))
    return table
