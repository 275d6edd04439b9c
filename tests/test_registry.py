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
