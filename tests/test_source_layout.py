"""The source's layout belongs to ``ruff format``: no file opts a statement out of it."""

from __future__ import annotations

import re

from kgnav.paths import REPO_ROOT

OPT_OUT = re.compile(r"#\s*fmt:\s*(skip|off)\b")


def test_no_statement_opts_out_of_the_formatter() -> None:
    offenders = [
        f"{path.relative_to(REPO_ROOT)}:{n}"
        for folder in ("kgnav", "tests", "benchmarks", "examples", "experiments")
        for path in sorted((REPO_ROOT / folder).rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if OPT_OUT.search(line) and path.name != "test_source_layout.py"
    ]
    assert not offenders, f"`# fmt: skip` / `# fmt: off` in {offenders[:10]} (and {max(0, len(offenders) - 10)} more)"
