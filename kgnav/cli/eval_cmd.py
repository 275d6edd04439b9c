"""``kgnav eval``: score R2R / REVERIE predictions on the Matterport3D connectivity graphs."""

from __future__ import annotations

import argparse
import gc
import json
from typing import Any

__all__ = ["add_parser", "format_table", "run"]


def add_parser(sub: Any) -> None:
    """Register ``eval`` on the CLI's sub-parsers."""
    p = sub.add_parser(
        "eval",
        help="score predictions (R2R / REVERIE) on the real navigation graphs",
        description="Score VLN predictions with the official metric definitions (kgnav.metrics).",
    )
    p.add_argument("--connectivity", required=True, help="folder of <scan>_connectivity.json (or one file)")
    p.add_argument("--annotations", required=True, help="R2R or REVERIE annotation JSON")
    p.add_argument("--predictions", required=True, help="JSON list of {instr_id, trajectory, pred_objid?}")
    p.add_argument("--objects", help="REVERIE objects-by-viewpoint JSON (needed for REVERIE goals)")
    p.add_argument("--task", choices=["r2r", "reverie"], help="override the detected task")
    p.add_argument("--spl", choices=["official", "duet"], default="official", help="SPL denominator variant")
    p.add_argument("--json", action="store_true", help="print one JSON object (fractions in [0, 1], metres)")
    p.add_argument("--strict", action="store_true", help="fail when an instruction has no prediction")
    p.set_defaults(handler=run)


def format_table(summary: dict[str, float | int]) -> str:
    """A two-row text table: metric names, then values (fractions as percentages, lengths in metres)."""
    from kgnav.metrics import METRICS

    names, values = [], []
    for key, value in summary.items():
        if key in ("n", "missing"):
            continue
        spec = METRICS[key]
        names.append(spec.name)
        values.append(f"{100 * value:.2f}" if spec.unit == "fraction" else f"{value:.2f}")
    widths = [max(len(a), len(b)) for a, b in zip(names, values, strict=True)]
    head = "  ".join(n.rjust(w) for n, w in zip(names, widths, strict=True))
    row = "  ".join(v.rjust(w) for v, w in zip(values, widths, strict=True))
    return f"{head}\n{row}\n(n = {summary['n']} scored, {summary['missing']} missing; SR/SPL/... in %, NE/TL in m)"


def run(args: argparse.Namespace) -> int:
    """Load, score, print."""
    from kgnav.datasets.vln import PendingPredictions

    gc.disable()  # a short command that builds millions of acyclic objects: collections would only walk them
    pending = PendingPredictions(args.predictions)  # read in a second process while this one loads the rest
    from kgnav.datasets.vln import load_annotations, load_objects
    from kgnav.eval.scoring import evaluate
    from kgnav.graph.mp3d import MatterportScans

    scans = MatterportScans(args.connectivity)
    objects = load_objects(args.objects) if args.objects else None
    episodes = load_annotations(args.annotations, objects=objects, task=args.task)
    for scan in sorted({e.scan for e in episodes} & set(scans)):
        scans[scan].distances  # noqa: B018  (all-pairs distances, computed while the predictions are read)
    predictions = pending.result()
    if not predictions:
        from kgnav.errors import PredictionError

        raise PredictionError(
            "holds no predictions (an empty list): there is nothing to score",
            source=args.predictions,
            fix="give the file `kgnav run --out` wrote, one {instr_id, trajectory} record per episode",
        )
    result = evaluate(scans, episodes, predictions, strict=args.strict, spl_variant=args.spl, source=args.predictions)
    if args.json:
        print(json.dumps(result.summary))
    else:
        print(format_table(result.summary))
    from kgnav.cli import finish

    return finish(0)  # the console script leaves here, without freeing what it read
