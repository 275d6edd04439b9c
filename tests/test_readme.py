"""The README starts with exactly the two set-up commands; CI runs the same test command."""

from __future__ import annotations

from kgnav.paths import REPO_ROOT


def test_first_lines_are_the_two_commands() -> None:
    lines = (REPO_ROOT / "README.md").read_text().splitlines()
    assert lines[2] == "```bash" and lines[5] == "```"
    install_and_demo, tests = lines[3], lines[4]
    assert "pip install 'torch==2.13.0' -e ." in install_and_demo and install_and_demo.endswith("kgnav demo")
    assert tests.endswith(".venv/bin/python -m pytest") and "'.[dev,all]'" in tests
    ci = (REPO_ROOT / ".ci" / "run").read_text()
    assert ".venv/bin/python -m pytest" in ci and "'torch==2.13.0' -e '.[dev,all]'" in ci


def _commands(text: str, prefix: str) -> list[list[str]]:
    """The ``kgnav ...`` command lines of a Markdown text's code blocks (continuations joined, comments cut)."""
    import shlex

    out, block, pending = [], False, ""
    for line in text.splitlines():
        if line.startswith("```"):
            block = not block
            continue
        if not block:
            continue
        line = pending + line.split("  #")[0].split(" # ")[0].strip()
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        pending = ""
        if line.startswith(prefix) and "[" not in line and "<" not in line:
            out.append(shlex.split(line)[1:])
    return out


def test_every_documented_command_parses() -> None:
    """Each ``kgnav train`` / ``kgnav run`` line the README and the system READMEs show is a valid command."""
    import pytest

    from kgnav.cli import build_parser
    from kgnav.registry import get
    from kgnav.systems.common import parse_config

    files = [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "kgnav" / "systems").glob("*/README.md"))]
    files += sorted((REPO_ROOT / "docs").rglob("*.md"))
    parser = build_parser()
    seen = 0
    for path in files:
        text = path.read_text()
        for argv in _commands(text, "kgnav train "):
            config = get("system", argv[1]).config()
            try:
                parse_config(config, argv[2:], f"kgnav train {argv[1]}")
            except SystemExit:
                pytest.fail(f"{path.name}: `kgnav {' '.join(argv)}` does not parse")
            seen += 1
        for argv in _commands(text, "kgnav run "):
            _, extra = parser.parse_known_args(argv)
            assert not extra, f"{path.name}: `kgnav {' '.join(argv)}`: unknown {extra}"
            seen += 1
    assert seen >= 15
