"""``kgnav train <system>`` is generated from each system's typed config: every field an option."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from kgnav.cli import main
from kgnav.registry import get, names

SYSTEMS = [n for n in names("system") if get("system", n).package is not None]
COMMON = (
    "--out",
    "--iterations",
    "--seed",
    "--device",
    "--threads",
    "--minutes",
    "--quiet",
    "--extend",
    "--snapshot-every",
)


def _leaves(config: type[Any]) -> list[str]:
    """The flag of every leaf field of a config (nested dataclasses flattened, as the command line is)."""
    import typing

    hints = typing.get_type_hints(config)
    out = []
    for f in dataclasses.fields(config):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            out += _leaves(kind)  # type: ignore[arg-type]
        elif typing.get_origin(kind) is dict:  # free-form (AZHPConfig.extra: keys of older runs), not an option
            continue
        else:
            out.append("--" + f.name.replace("_", "-"))
    return out


def test_every_system_with_a_package_trains_from_the_command_line() -> None:
    assert set(SYSTEMS) == {"akcr", "azhp", "hspnav", "sfodnav", "smcn"}


@pytest.mark.parametrize("name", SYSTEMS)
def test_the_help_lists_the_common_options_and_every_config_field(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", name, "--help"]) == 0
    text = capsys.readouterr().out
    flags = _leaves(get("system", name).config())
    assert len(flags) == len(set(flags)), "two fields of one system's configs share a name"
    missing = [f for f in (*COMMON, *flags) if f not in text]
    assert not missing, missing
    assert f"usage: kgnav train {name}" in text


def test_the_common_options_mean_the_same_in_every_system() -> None:
    from kgnav.systems.common import Common

    common = {f.name for f in dataclasses.fields(Common)}
    for name in SYSTEMS:
        config = get("system", name).config()
        assert issubclass(config, Common) and common <= {f.name for f in dataclasses.fields(config)}


def test_the_variant_choices_are_the_variants() -> None:
    """The command line's --variant choices (Literal types) are exactly the variants the models know."""
    from typing import get_args

    from kgnav.systems.akcr.model import AKCR_VARIANTS, AKCRVariant
    from kgnav.systems.azhp.model import VARIANTS as AZHP_VARIANTS
    from kgnav.systems.azhp.model import Variant as AZHPVariant
    from kgnav.systems.sfodnav.model import VARIANTS as SF_VARIANTS
    from kgnav.systems.sfodnav.model import Variant as SFVariant

    for choices, variants in ((AZHPVariant, AZHP_VARIANTS), (AKCRVariant, AKCR_VARIANTS), (SFVariant, SF_VARIANTS)):
        assert list(get_args(choices)) == list(variants)


def test_the_world_choices_are_the_worlds_and_regions() -> None:
    from typing import get_args

    from kgnav.graph.grid_layouts import LAYOUTS, REGIONS
    from kgnav.systems.sfodnav.model import World

    assert list(get_args(World)) == [*LAYOUTS, *REGIONS]
