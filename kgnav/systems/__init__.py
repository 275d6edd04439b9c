"""kgnav's learned systems, one folder each, named in the registry under the kind ``system``.

A system (``kgnav/systems/<name>/``) brings a :class:`System`: its paper, the planner that runs a trained
run, and a :class:`Probe` — a tiny fixed task its learner must be able to solve. The meta tests are
generated from the registry (``tests/systems``): every system trains on its probe and must then solve it,
and every parameter group of its model must get a gradient from its learner's updates. A plug-in adds a
system the same way (``registry.register("system", name, "pkg.module:SYSTEM")``), and the tests cover it.

Examples:
    >>> from kgnav.registry import names
    >>> names("system")
    ['akcr', 'azhp', 'hspnav', 'sfodnav', 'smcn']
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kgnav.errors import ConfigError

__all__ = ["Probe", "System", "Verdict", "gradient_norms", "starved_groups"]


@dataclass(frozen=True)
class Verdict:
    """What a probe measured after training on its task, against the bound it must meet.

    Attributes:
        what: What was measured (``"success on the 4 training episodes"``).
        value: The measurement.
        bound: The bound it must meet.
        higher: ``True``: ``value >= bound`` passes; ``False``: ``value <= bound``.
    """

    what: str
    value: float
    bound: float
    higher: bool = True

    @property
    def passed(self) -> bool:
        """Whether the value meets the bound (a NaN never does)."""
        if math.isnan(self.value):
            return False
        return self.value >= self.bound if self.higher else self.value <= self.bound

    def __str__(self) -> str:
        sign = ">=" if self.higher else "<="
        return f"{self.what}: {self.value:.4g} (must be {sign} {self.bound:.4g})"


@dataclass(frozen=True)
class Probe:
    """A tiny fixed task a system's learner must solve, and the learners whose gradients are checked.

    Attributes:
        task: The task in words (episodes, model size, budget).
        solve: ``solve(folder) -> Verdict``: train on the task into ``folder`` (CPU, one thread, well under a
            minute), then measure the trained system on the same task.
        learners: ``learners() -> [(label, learner, budget), ...]``: a tiny learner of each training stage
            (or variant) and the update budget its phases are laid over, for :func:`gradient_norms`.
        inert: Parameter groups that the paper's own equations leave without a gradient on the probe's
            task, each with why (group name -> reason); the gradient test leaves them out and checks that
            each still exists. A bug never goes here: only a property of the method as published.
    """

    task: str
    solve: Callable[[Path], Verdict]
    learners: Callable[[], list[tuple[str, Any, int]]]
    inert: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class System:
    """A learned system as the registry knows it.

    Attributes:
        name: Its registry name (``kgnav train <name>``).
        paper: The paper it implements.
        planner: The planner (registry kind ``planner``) that runs a trained run (``None``: not an agent,
            e.g. map completion).
        probe: Builds the system's :class:`Probe` (imports torch and the system's modules when called).
        needs_data: The ``../shared/data`` sub-folder its probe reads (``None``: runs on the embedded defaults).
        tiny_run: ``tiny_run(folder) -> checkpoint``: a tiny run of the system (untrained or a few updates) for
            the contract meta test, which runs its planner on every env (``None`` returned: the data it is
            built from is missing).
        runs_on: The envs its planner runs on, each with the env options it needs (HSPNav: objectnav's
            sub-goal layout); on every other env it must refuse with :class:`~kgnav.errors.IncompatibleAgent`.
        package: The system's package (``kgnav.systems.azhp``): its ``config.Config`` is the typed
            configuration ``kgnav train <name>`` is generated from, its ``learner.train(config, out)`` trains.
        load: ``load(run, device)``: the trained model of one of its runs, for another system that reads it
            through the registry (HSPNav's ``--completion`` asks ``get("system", "smcn").load``): systems
            never import each other.
    """

    name: str
    paper: str
    planner: str | None
    probe: Callable[[], Probe]
    needs_data: str | None = None
    package: str | None = None
    tiny_run: Callable[[Path], str | None] | None = None
    runs_on: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    load: Callable[[str | Path, str], Any] | None = None

    def config(self) -> type[Any]:
        """The system's typed training configuration (``kgnav train <name> --help`` lists its fields)."""
        from importlib import import_module

        if self.package is None:
            raise ConfigError("system", self.name, fix="a system with a package (its config.py and learner.py)")
        return import_module(f"{self.package}.config").Config  # type: ignore[no-any-return]

    def train(self, config: Any, out: str | Path) -> Any:
        """Train (or resume) into ``out``; returns the :class:`~kgnav.systems.common.Run`.

        A resume with another configuration or budget is refused first, before anything is built
        (:func:`~kgnav.systems.common.check_resume`); the run's ``config.json`` records this one.
        """
        from importlib import import_module

        if self.package is None:
            raise ConfigError("system", self.name, fix="a system with a package (its config.py and learner.py)")
        from kgnav.runs import COMMAND

        from .common import check_resume, command_json

        check_resume(config, out, self.name)  # before the learner builds anything
        token = COMMAND.set(command_json(config))
        try:
            return import_module(f"{self.package}.learner").train(config, out)
        finally:
            COMMAND.reset(token)


def _group(parameter: str) -> str:
    """A parameter's group: the module that owns it (``"sf.layers.0"`` for ``"sf.layers.0.weight"``)."""
    return parameter.rpartition(".")[0] or parameter


def gradient_norms(learner: Any, budget: int, updates: Iterable[int] | None = None) -> dict[str, float]:
    """The largest gradient norm each parameter group of ``learner.model`` gets over its updates.

    Runs ``learner.update(i, learner.phase(i, budget))`` for ``i`` in ``updates`` (default: every update of
    the budget, in order, so that each training phase is met), back-propagates each loss and takes each
    group's gradient norm; no optimiser step is taken. An update without a loss (collecting only) counts
    as no gradient.
    """
    model = learner.model
    norms = {_group(n): 0.0 for n, p in model.named_parameters() if p.requires_grad}
    for i in range(budget) if updates is None else updates:
        update = learner.update(i, learner.phase(i, budget))
        if update.loss is None:
            continue
        model.zero_grad(set_to_none=True)
        update.loss.backward()
        squares: dict[str, float] = {}
        for name, p in model.named_parameters():
            if p.requires_grad and p.grad is not None:
                squares[_group(name)] = squares.get(_group(name), 0.0) + float(p.grad.detach().pow(2).sum())
        for group, sq in squares.items():
            norms[group] = max(norms[group], math.sqrt(sq))
    model.zero_grad(set_to_none=True)
    return norms


def starved_groups(norms: dict[str, float], relative: float = 1e-5) -> dict[str, float]:
    """The groups whose gradient norm is below ``relative`` times the largest group's (zero included).

    A group a millionth as strong as the action layer is, for an optimiser with a learning rate tuned to the
    rest, a group that does not learn (AKCR-AH's enrichment weights at 4e-7 against 2.6).
    """
    top = max(norms.values(), default=0.0)
    return {g: n for g, n in norms.items() if not n > relative * top}
