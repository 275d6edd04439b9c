"""The one hierarchy of errors that kgnav raises for bad input.

Every error names where the bad value came from (``file:line``, a record index or a field), the value
itself, and how to fix it. Each class also subclasses the built-in exception a Python user would expect,
so ``except KeyError`` or ``except ValueError`` keeps working.

Examples:
    >>> from kgnav.errors import NodeNotFound
    >>> try:
    ...     raise NodeNotFound("abc", where="scan 17DRP5sb8fy")
    ... except KeyError as err:
    ...     print(err)
    unknown node 'abc' in scan 17DRP5sb8fy; use one of the graph's node ids (graph.ids)
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "ConfigError",
    "DataFormatError",
    "DataNotFound",
    "EmptyRun",
    "IncompatibleAgent",
    "KgnavError",
    "NoPathError",
    "NodeNotFound",
    "PredictionError",
    "ServiceError",
    "UnknownComponent",
]


def _join(parts: Iterable[str | None]) -> str:
    return "; ".join(p for p in parts if p)


class KgnavError(Exception):
    """Base class of every error kgnav raises on purpose."""

    def __str__(self) -> str:  # KeyError would otherwise repr() its message
        return str(self.args[0]) if self.args else ""


class DataFormatError(KgnavError, ValueError):
    """A file or record does not have the shape kgnav expects.

    Args:
        message: What is wrong, naming the bad value.
        source: The file (or other source) it came from.
        line: 1-based line number in ``source``, when known.
        record: 0-based record index in ``source``, when lines do not apply (JSON arrays).
        fix: How the user can fix it.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | Path | None = None,
        line: int | None = None,
        record: int | None = None,
        fix: str | None = None,
    ) -> None:
        self.source = str(source) if source is not None else None
        self.line = line
        self.record = record
        self.fix = fix
        where = self.source or ""
        if line is not None:
            where += f":{line}"
        if record is not None:
            where += f": record {record}"
        super().__init__(_join([f"{where}: {message}" if where else message, fix]))


class PredictionError(DataFormatError):
    """A prediction (trajectory or object choice) cannot be scored.

    Args:
        message: What is wrong with it.
        source: The predictions file.
        instr_id: The instruction id of the bad prediction.
        step: Index of the bad step in its trajectory, when a step is at fault.
        fix: How to fix it.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | Path | None = None,
        instr_id: str | None = None,
        step: int | None = None,
        fix: str | None = None,
    ) -> None:
        self.instr_id = instr_id
        self.step = step
        where = []
        if instr_id is not None:
            where.append(f"instr_id {instr_id!r}")
        if step is not None:
            where.append(f"step {step}")
        text = f"{', '.join(where)}: {message}" if where else message
        super().__init__(text, source=source, fix=fix)


class NodeNotFound(KgnavError, KeyError):
    """A node id (viewpoint, entity, cell) is not in the graph it was looked up in."""

    def __init__(self, node: object, *, where: str | None = None, fix: str | None = None) -> None:
        self.node = node
        place = f" in {where}" if where else ""
        super().__init__(_join([f"unknown node {node!r}{place}", fix or "use one of the graph's node ids (graph.ids)"]))


class NoPathError(KgnavError, ValueError):
    """Two nodes lie in different connected components."""

    def __init__(self, source: object, target: object, *, where: str | None = None) -> None:
        self.source_node = source
        self.target_node = target
        place = f" in {where}" if where else ""
        super().__init__(
            f"no path from {source!r} to {target!r}{place}; they lie in different connected "
            "components (see graph.components())"
        )


class UnknownComponent(KgnavError, KeyError):
    """A registry lookup named a component that is not registered."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid names: {', '.join(self.valid) or '(none)'}")


class DataNotFound(KgnavError, FileNotFoundError):
    """A data file or folder the user pointed at does not exist."""

    def __init__(self, path: str | Path, *, what: str, fix: str | None = None) -> None:
        self.path = str(path)
        super().__init__(_join([f"{what} not found: {path}", fix]))


class ConfigError(KgnavError, ValueError):
    """A configuration value or option is out of range or inconsistent."""

    def __init__(self, field: str, value: object, *, fix: str) -> None:
        self.field = field
        self.value = value
        super().__init__(f"bad value for {field}: {value!r}; {fix}")


class IncompatibleAgent(ConfigError):
    """An agent cannot act on a task: it needs something the task (or its wrappers) does not provide."""

    def __init__(self, agent: str, task: str, missing: Iterable[str]) -> None:
        self.agent = agent
        self.task = task
        self.missing = list(missing)
        needs = "; ".join(self.missing)
        super().__init__("agent", agent, fix=f"{agent!r} cannot act on a {task!r} task; it needs {needs}")


class EmptyRun(KgnavError, ValueError):
    """A run produced no episode (an environment without episodes, or an empty selection)."""

    def __init__(self, env: str, *, fix: str) -> None:
        self.env = env
        super().__init__(f"the run on {env!r} produced no episode; {fix}")


class LearnerLost(KgnavError, RuntimeError):
    """A data-parallel learner process stopped mid-run; the run folder keeps its last complete checkpoint."""

    def __init__(self, folder: str, rank: int, iteration: int, cause: str) -> None:
        self.folder, self.rank, self.iteration = folder, rank, iteration
        super().__init__(
            f"{folder}: the learner of rank {rank} stopped mid-run ({cause}); the run keeps its checkpoint at "
            f"update {iteration}: run the same command again to resume from it"
        )


class ServiceError(KgnavError, RuntimeError):
    """The sub-goal service refused a request (its HTTP status and its message, which names the field)."""

    def __init__(self, status: int, detail: str) -> None:
        self.status = status
        self.detail = detail
        super().__init__(f"service answered {status}: {detail}")


def _rebuild(cls: type[KgnavError], args: tuple[object, ...], state: dict[str, object]) -> KgnavError:
    """An unpickled :class:`KgnavError`: its message and attributes, without calling its ``__init__``."""
    err = cls.__new__(cls)
    err.args = args
    err.__dict__.update(state)
    return err


def _reduce(self: KgnavError) -> tuple[object, ...]:
    return _rebuild, (type(self), self.args, dict(self.__dict__))


# an error raised in a worker process (kgnav run --workers, --ray) reaches the parent as itself: the
# subclasses' keyword-only __init__ cannot be called again with the message alone
KgnavError.__reduce__ = _reduce  # type: ignore[method-assign,assignment]
