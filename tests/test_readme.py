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
