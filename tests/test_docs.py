"""The docs site's sources: its Python examples compile and import what exists, and nothing left the README unmoved."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess

import pytest

from kgnav.paths import REPO_ROOT

DOCS = REPO_ROOT / "docs"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
README_BEFORE_THE_SITE = "f3123ba"
"""The last commit whose README held the guides and system sections the docs site now holds."""


def _python_blocks() -> list[tuple[str, str]]:
    out = []
    for path in sorted(DOCS.rglob("*.md")):
        for k, code in enumerate(BLOCK.findall(path.read_text())):
            out.append((f"{path.relative_to(REPO_ROOT)}#{k}", code))
    return out


@pytest.mark.parametrize(("where", "code"), _python_blocks(), ids=[w for w, _ in _python_blocks()])
def test_a_python_example_compiles_and_its_kgnav_imports_exist(where: str, code: str) -> None:
    tree = ast.parse(code, filename=where)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("kgnav"):
            module = importlib.import_module(node.module)
            missing = [a.name for a in node.names if not hasattr(module, a.name)]
            assert not missing, f"{where}: {node.module} has no {missing}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("kgnav"):
                    importlib.import_module(alias.name)


def test_every_line_that_left_the_readme_is_in_the_docs_or_an_experiment() -> None:
    """Moved, not dropped: each line of the README before the site is in the README, a docs page or a results page."""
    try:
        before = subprocess.run(
            ["git", "show", f"{README_BEFORE_THE_SITE}:README.md"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip(f"needs the git history (commit {README_BEFORE_THE_SITE})")
    homes = [REPO_ROOT / "README.md", *DOCS.rglob("*.md"), *(REPO_ROOT / "experiments").rglob("README.md")]

    def key(line: str) -> str:  # a heading may have moved a level
        return line.strip().lstrip("#").strip()

    kept = {key(line) for path in homes for line in path.read_text().splitlines()}
    lost = [line for line in before.splitlines() if key(line) and key(line) not in kept]
    assert not lost, f"{len(lost)} README lines are nowhere now, e.g. {lost[:3]}"


def test_the_readme_is_one_screenful_of_commands() -> None:
    assert len((REPO_ROOT / "README.md").read_text().splitlines()) <= 300
