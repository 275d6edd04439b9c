"""Every learned system can learn: generated from the registry's ``system`` kind (kgnav.systems).

For each system, (1) it trains on its probe's tiny fixed task and must then solve it, and (2) every parameter
group of its model gets a gradient from its learner's updates, in every stage (but the groups its probe
declares inert by the paper's own equations, each with why). A plug-in system is covered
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
    "azhp": "issue 43: 5 of the 8 training episodes after 60 updates; at lr 3e-3 Base-Net solves 8/8 at 100 updates "
    "and full 6/8 at 100 and 150, 7/8 at 200: its training rollouts (the teacher's zones) solve 8/8, and at test "
    "each failure is a step where GZS's zone lacks the teacher's node. GZS's arg-max hits L_zs's label on 0.81-0.93 "
    "of the rows (log.csv zs_acc; a uniform pick 0.40); GZS width 32 gives 7/8, lambda_zs 10 gives 2/8",
}
STARVED_YET: dict[str, str] = {}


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
    starved, seen = {}, set()
    probe = system.probe()
    for label, learner, budget in probe.learners():
        norms = gradient_norms(learner, budget)
        assert norms, f"{name} {label}: no trainable parameter"
        seen |= set(norms)
        starved |= {f"{label}: {g}": norm for g, norm in starved_groups(norms).items() if g not in probe.inert}
    assert not starved, f"{name}: groups without a gradient (norm, against the largest group's): {starved}"
    assert set(probe.inert) <= seen, f"{name} declares inert groups it does not have: {set(probe.inert) - seen}"
