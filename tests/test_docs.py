"""The docs site's sources: its Python examples compile and import what exists, and nothing left the README unmoved."""

from __future__ import annotations

import ast
import contextlib
import importlib
import re
import subprocess
from pathlib import Path

import pytest

from kgnav.paths import REPO_ROOT, data_root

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


YOURS = {
    "docs/guides/training.md#0": "import numpy as np\nactions, i = np.zeros(64, np.int64), 0",
    "docs/guides/service.md#0": "import numpy as np\n"
    "from kgnav.serve.app import DEFAULT_CATEGORIES\n"
    "local_labels = np.full((64, 64), len(DEFAULT_CATEGORIES), np.uint8)  # unknown\n"
    "local_labels[20:44, 20:44] = 0  # seen floor around the robot\n"
    "x, y, theta = 1.0, -2.0, 0.7\n"
    "positions, edges = [[k, 0.0, 0.0] for k in range(8)], [[k, k + 1] for k in range(7)]",
}
"""The names a guide's example leaves to the reader (its robot's map and pose, its agent's actions), set before it."""


@pytest.mark.parametrize(("where", "code"), _python_blocks(), ids=[w for w, _ in _python_blocks()])
def test_a_python_example_runs(where: str, code: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each example runs as a user would run it from a checkout: beside ``knowledge/``, with ``../shared/data``.

    The working folder is a scratch copy of that layout (links to the repository's ``knowledge/`` and to the
    data), so an example that writes files writes them there. A service example talks to the service run
    in a thread of this process (the address it names is replaced by that one's).
    """
    data = data_root()
    uses_data = "../shared/data" in code or "AtLocation.csv" in code or 'make("reverie"' in code
    if uses_data and not data.is_dir():
        pytest.skip(f"{where} reads {data}; set KGNAV_DATA to the data folder")
    work = tmp_path / "checkout"
    work.mkdir()
    (work / "knowledge").symlink_to(REPO_ROOT / "knowledge")
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "data").symlink_to(data)
    (work / "AtLocation.csv").symlink_to(data / "knowledge" / "aloof_conceptnet56_household" / "AtLocation.csv")
    monkeypatch.chdir(work)
    namespace: dict[str, object] = {"__name__": "__example__"}
    with contextlib.ExitStack() as stack:
        if "kgnav.serve" in code:
            pytest.importorskip("uvicorn", reason=f"{where} needs the service: pip install 'kgnav[serve]'")
            import kgnav.serve
            from kgnav.serve.app import create_app
            from kgnav.serve.local import serving

            url = stack.enter_context(serving(create_app()))
            real = kgnav.serve.Client
            monkeypatch.setattr(kgnav.serve, "Client", lambda _address, **kw: real(url, **kw))
        exec(compile(YOURS.get(where, ""), f"{where} (the reader's names)", "exec"), namespace)
        exec(compile(code, where, "exec"), namespace)


CORRECTED = {
    'venv.infos[i]["task"], venv.infos[i]["teacher"]  # the per-episode infos agents read': "a step's info has no "
    "task (only an episode's first does): the example raised KeyError once it ran; it reads each where it is",
}
"""Lines of the README before the site that were wrong, each with why (corrected, not dropped)."""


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

    kept = {key(line) for path in homes for line in path.read_text().splitlines()} | set(CORRECTED)
    lost = [line for line in before.splitlines() if key(line) and key(line) not in kept]
    assert not lost, f"{len(lost)} README lines are nowhere now, e.g. {lost[:3]}"


def test_the_readme_is_one_screenful_of_commands() -> None:
    assert len((REPO_ROOT / "README.md").read_text().splitlines()) <= 300
