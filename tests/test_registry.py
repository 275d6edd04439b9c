"""The registry names components and lists valid names on a miss; errors read well."""

from __future__ import annotations

import pytest

from kgnav import registry
from kgnav.errors import DataFormatError, KgnavError, UnknownComponent


def test_builtin_loaders_resolve() -> None:
    from kgnav.graph.mp3d import load_connectivity

    assert registry.get("loader", "mp3d") is load_connectivity


def test_unknown_name_lists_valid_ones() -> None:
    with pytest.raises(UnknownComponent, match="unknown loader 'nope'; valid names: .*mp3d") as info:
        registry.get("loader", "nope")
    assert isinstance(info.value, KeyError) and isinstance(info.value, KgnavError)


def test_conflicting_registration() -> None:
    reg = registry.Registry()
    reg.register("planner", "x", "a:b")
    reg.register("planner", "x", "a:b")  # same target: fine
    with pytest.raises(ValueError, match="already registered"):
        reg.register("planner", "x", "c:d")


def test_data_format_error_message() -> None:
    err = DataFormatError("bad weight 'x'", source="f.csv", line=12, fix="use a number")
    assert str(err) == "f.csv:12: bad weight 'x'; use a number"
    assert isinstance(err, ValueError)


def test_every_registered_component_resolves() -> None:
    from kgnav.systems import System

    for kind in registry.REGISTRY.kinds():
        for name in registry.names(kind):
            component = registry.get(kind, name)
            if kind == "system":
                assert isinstance(component, System) and component.name == name, (kind, name)
            else:
                assert callable(component), (kind, name)


def test_kg_formats_come_from_the_registry() -> None:
    from kgnav.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["kg", "load", "x.csv", "--format", "triples", "--out", "o"])
    assert args.format == "triples"
    assert {"conceptnet", "jsonld", "vg", "rdf", "csv", "triples"} <= set(registry.names("format"))


def test_load_dispatches_a_registered_format(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A format registered under kind "format" is what kgnav.knowledge.load reads files with."""
    from kgnav.knowledge import load
    from kgnav.knowledge.loaders import LoadReport

    def upper_pairs(path, builder, *, lang, errors, progress):  # type: ignore[no-untyped-def]
        rows = [line.split("=") for line in path.read_text().splitlines()]
        for head, tail in rows:
            builder.add(head, "IsA", tail)
        return LoadReport(source=str(path), rows=len(rows))

    registry.register("format", "pairs-test", upper_pairs)
    path = tmp_path / "facts.txt"
    path.write_text("cat=animal\ndog=animal\n")
    kg = load(path, format="pairs-test")
    assert kg.num_edges == 2 and {"cat", "dog", "animal"} == set(kg.entities)
    with pytest.raises(UnknownComponent, match="pairs-test"):
        load(path, format="nope")
