"""Every learned system can learn: generated from the registry's ``system`` kind (kgnav.systems).

For each system, (1) it trains on its probe's tiny fixed task and must then solve it, and (2) every parameter
group of its model gets a gradient from its learner's updates, in every stage. A plug-in system is covered
as soon as it is registered.

Systems that do not pass yet are strict expected failures, each naming the issue that fixes it: the day
the fix lands the test passes, the strict mark fails, and the mark must go.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from kgnav.paths import data_root
from kgnav.registry import REGISTRY
from kgnav.systems import System, gradient_norms, starved_groups

torch = pytest.importorskip("torch")

SYSTEMS = REGISTRY.names("system")

CANNOT_SOLVE_YET = {
    "azhp": "issue 43: 7 of the 8 training episodes after 60 updates and after 100; the eighth is never solved",
    "sfodnav": "issue 41: 13 % OSR on X2's pairs in its training render; exact successor features on its learned phi "
    "reach 30 % and on centred pixels 39 %",
}
STARVED_YET = {
    "azhp": "issue 43: variant szp's phi (szp.w_1-3) and GZS get none; base, heuristic and ssm hold zone modules "
    "they never use; full's szp.w_h gets 1e-9 of the largest group's",
}


def _system(name: str) -> System:
    system: System = REGISTRY.get("system", name)
    if system.needs_data and not (data_root() / system.needs_data).exists():
        pytest.skip(f"the {name} probe reads {data_root() / system.needs_data}; set KGNAV_DATA to its parent")
    return system


def _expect(name: str, known: dict[str, str], request: pytest.FixtureRequest) -> None:
    if name in known:
        request.applymarker(pytest.mark.xfail(reason=known[name], strict=True))


@pytest.mark.parametrize("name", SYSTEMS)
def test_the_learner_solves_its_tiny_task(name: str, tmp_path: Path, request: pytest.FixtureRequest) -> None:
    system = _system(name)
    _expect(name, CANNOT_SOLVE_YET, request)
    torch.manual_seed(0)
    torch.set_num_threads(1)
    verdict = system.probe().solve(tmp_path / name)
    assert verdict.passed, f"{name} on {system.probe().task}: {verdict}"


@pytest.mark.parametrize("name", SYSTEMS)
def test_every_parameter_group_gets_a_gradient(name: str, request: pytest.FixtureRequest) -> None:
    system = _system(name)
    _expect(name, STARVED_YET, request)
    torch.manual_seed(0)
    torch.set_num_threads(1)
    starved = {}
    for label, learner, budget in system.probe().learners():
        norms = gradient_norms(learner, budget)
        assert norms, f"{name} {label}: no trainable parameter"
        starved |= {f"{label}: {group}": norm for group, norm in starved_groups(norms).items()}
    assert not starved, f"{name}: groups without a gradient (norm, against the largest group's): {starved}"
