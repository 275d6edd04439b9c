"""A fifth system needs no edit outside its own package: registered under ``system``, it trains from the CLI.

The package below is what a plug-in brings (``registry.register("system", name, "pkg:SYSTEM")`` from its
``kgnav.plugins`` entry point): a typed config, a learner on the shared loop and a probe. ``kgnav train``
generates its command line from the config, trains it into a run folder, and refuses a changed resume,
with no line of kgnav edited.
"""

from __future__ import annotations

import json
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from kgnav.cli import main
from kgnav.registry import REGISTRY

pytest.importorskip("torch")

FILES = {
    "__init__.py": """
        from kgnav.systems import Probe, System, Verdict


        def probe():
            return Probe("fit y = 3x", lambda folder: Verdict("loss", 0.0, 1.0, higher=False), lambda: [])


        SYSTEM = System(name="toyfit", paper="none", planner=None, probe=probe, package="kgnav_toyfit")
    """,
    "config.py": '''
        from dataclasses import dataclass

        from kgnav.systems.common import Common


        @dataclass(frozen=True, kw_only=True)
        class Config(Common):
            """Fit a line."""

            lr: float = 0.1
            """Learning rate."""
    ''',
    "model.py": "",
    "evaluate.py": "",
    "learner.py": """
        from pathlib import Path

        import torch

        from kgnav.systems.common import Run
        from kgnav.train.loop import train_loop
        from kgnav.train.spec import LoopSpec, Update


        class Fit:
            columns = ()

            def __init__(self):
                self.model = torch.nn.Linear(1, 1)
                self.x = torch.linspace(-1, 1, 32).unsqueeze(1)

            def phase(self, iteration, budget):
                return "fit"

            def update(self, iteration, phase):
                return Update(torch.nn.functional.mse_loss(self.model(self.x), 3 * self.x))

            def config(self):
                return {}

            def state_dict(self):
                return {}

            def load_state_dict(self, state):
                pass


        def train(config, out):
            spec = LoopSpec(iterations=config.iterations, seed=config.seed, lr=config.lr, threads=config.threads)
            return Run(Path(out), train_loop(Fit(), spec, out, quiet=True, system="toyfit"))
    """,
}


@pytest.fixture
def toyfit(tmp_path: Path) -> Iterator[None]:
    package = tmp_path / "kgnav_toyfit"
    package.mkdir()
    for name, text in FILES.items():
        (package / name).write_text(textwrap.dedent(text))
    sys.path.insert(0, str(tmp_path))
    REGISTRY.register("system", "toyfit", "kgnav_toyfit:SYSTEM")
    try:
        yield
    finally:
        REGISTRY._entries["system"].pop("toyfit", None)
        sys.path.remove(str(tmp_path))
        for module in [m for m in sys.modules if m.startswith("kgnav_toyfit")]:
            del sys.modules[module]


def test_a_registered_system_trains_from_the_generated_command_line(
    toyfit: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["train", "toyfit", "--help"]) == 0
    assert "Fit a line." in (shown := capsys.readouterr().out) and "--lr FLOAT" in shown
    assert main(["train", "toyfit", "--iterations", "60", "--out", str(out), "--quiet"]) == 0
    assert (out / "COMPLETE").is_file() and json.loads((out / "config.json").read_text())["system"] == "toyfit"
    rows = (out / "log.csv").read_text().splitlines()
    assert len(rows) == 61 and float(rows[-1].split(",")[5]) < 0.1 * float(rows[1].split(",")[5])
    capsys.readouterr()
    assert main(["train", "toyfit", "--iterations", "60", "--lr", "0.5", "--out", str(out)]) == 2
    assert "--lr (0.1 -> 0.5)" in capsys.readouterr().err
