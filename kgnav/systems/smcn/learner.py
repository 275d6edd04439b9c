"""``train(config, out)`` for the completion network: samples, the shared loop, the held-out table."""

from __future__ import annotations

from pathlib import Path

from kgnav.systems.common import Run, project

from .config import Config

__all__ = ["train"]


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) the SMCN into ``out``; then, with ``config.eval``, score it on held-out houses."""
    from kgnav.train.smcn import SMCNRun, completion_table, train_smcn

    run = Run(Path(out), train_smcn(project(config, SMCNRun), out, **config.loop_options()))
    if config.eval:
        table = completion_table(
            out, test_houses=config.test_houses, device=config.device, allow_partial=not run.complete
        )
        run.evaluation = table
        print(
            f"held-out houses: {table['test_houses']} ({table['samples']} samples, "
            f"{100 * table['observed_fraction']:.1f} % of cells observed)"
        )
        print(f"{'method':>22}  unobserved acc  unobserved mIoU  all acc  all mIoU")
        for r in table["rows"]:
            print(
                f"{r['method']:>22}  {100 * r['unobserved_acc']:14.1f}  {100 * r['unobserved_miou']:15.1f}"
                f"  {100 * r['all_acc']:7.1f}  {100 * r['all_miou']:8.1f}"
            )
    return run
