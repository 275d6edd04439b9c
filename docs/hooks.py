"""mkdocs hooks: the experiments' READMEs and pictures join the site, and the API reference is generated.

- Every ``experiments/**/README.md`` and the pictures beside them become pages and files of the site at
  the same paths, so that a system page links to its results and an experiment README's own links hold.
- ``<!-- include: PATH -->`` in a page is replaced by the file at PATH (from the repository root): a
  system page shows its system folder's README.
- ``<!-- benchmark docstrings -->`` is replaced by every ``benchmarks/*.py`` script's docstring: what it
  compares and its targets, as the script states them.
- ``reference/<module>.md`` is generated for every public module of ``kgnav`` (``::: kgnav.x.y``, rendered
  by mkdocstrings from the docstrings), with ``reference/index.md`` listing them.
"""

from __future__ import annotations

import pkgutil
import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]
INCLUDE = re.compile(r"<!-- include: (\S+) -->")
BENCHMARKS = "<!-- benchmark docstrings -->"


def benchmark_docstrings() -> str:
    """One section per ``benchmarks/*.py``: its command, then its docstring."""
    import ast

    parts = []
    for script in sorted((ROOT / "benchmarks").glob("*.py")):
        text = ast.get_docstring(ast.parse(script.read_text())) or "(no docstring)"
        parts.append(f"### `python benchmarks/{script.name}`\n\n{text}\n")
    return "\n".join(parts)


def public_modules() -> list[str]:
    """Every module of ``kgnav`` whose dotted name has no part starting with ``_`` (sorted)."""
    import kgnav

    names = ["kgnav"]
    for info in pkgutil.walk_packages(kgnav.__path__, "kgnav."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def _reference(config: Any) -> list[File]:
    pages, lines = [], ["# API reference", "", "Generated from the docstrings, one page a module.", ""]
    for name in public_modules():
        uri = f"reference/{name.replace('.', '/')}.md"
        pages.append(File.generated(config, uri, content=f"# `{name}`\n\n::: {name}\n"))
        depth = name.count(".")
        lines.append(f"{'    ' * depth}- [`{name}`]({uri.removeprefix('reference/')})")
    pages.append(File.generated(config, "reference/index.md", content="\n".join(lines) + "\n"))
    return pages


def on_files(files: Files, config: Any) -> Files:
    """Add the experiments' pages and pictures, and the generated API reference."""
    for path in sorted((ROOT / "experiments").rglob("*")):
        rel = path.relative_to(ROOT).as_posix()
        if any(part in {"runs", "records", "curves"} or part.startswith(".") for part in path.parts):
            continue
        if path.name == "README.md" or path.suffix == ".png":
            files.append(File.generated(config, rel, abs_src_path=str(path)))
    for page in _reference(config):
        files.append(page)
    return files


def _demoted(text: str) -> str:
    """Markdown with every heading one level down (outside code blocks): an included file's ``#`` is ``##``."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        out.append("#" + line if not fenced and line.startswith("#") else line)
    return "\n".join(out) + "\n"


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Replace each ``<!-- include: PATH -->`` by that file's text, its headings one level down.

    An experiment README links the repository's ``docs/`` folder from two levels down (``../../docs/``):
    on the site those pages are the docs' own, two levels up.
    """
    if page.file.src_uri.startswith("experiments/"):
        markdown = markdown.replace("](../../docs/", "](../../")
    if BENCHMARKS in markdown:
        markdown = markdown.replace(BENCHMARKS, benchmark_docstrings())
    return INCLUDE.sub(lambda m: _demoted((ROOT / m.group(1)).read_text()), markdown)
