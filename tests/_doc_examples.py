"""The Python examples of the documentation pages, run as the tests' own code (so that the docs show tested code)."""

import re
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).parents[1]
DOCS = ROOT / "docs"
_HEADING = re.compile(r"^(#+) (.*)$")
_FENCE = re.compile(r"^```(\S*)\s*$")


class DocExample(NamedTuple):
    """One ```python block of a page: ``page`` as ``docs/`` names it (``"README.md"`` for the README)."""

    page: str
    index: int      # its place among the page's python blocks, from 0
    heading: str    # the text of the heading it is under ("" above the first)
    code: str


def page_path(page: str) -> Path:
    """The file of ``page``: ``README.md`` at the top of the repository, any other name in ``docs/``."""
    return ROOT / page if page == "README.md" else DOCS / page


def doc_examples() -> list[DocExample]:
    """Every ```python block of README.md and docs/*.md, in page order and then in the order of each page."""
    pages = ["README.md"] + sorted(path.name for path in DOCS.glob("*.md"))
    return [example for page in pages for example in page_examples(page)]


def page_examples(page: str) -> list[DocExample]:
    """The ```python blocks of ``page``, each with the heading it is under."""
    examples, heading, fence, code = [], "", None, []
    for line in page_path(page).read_text().splitlines(keepends=True):
        opening = _FENCE.match(line)
        if fence is None and opening:
            fence, code = opening.group(1), []
        elif fence is not None and line.startswith("```"):
            if fence == "python":
                examples.append(DocExample(page, len(examples), heading, "".join(code)))
            fence = None
        elif fence is not None:
            code.append(line)
        elif _HEADING.match(line):
            heading = _HEADING.match(line).group(2).strip()
    assert fence is None, f"{page}: a code block is not closed"
    return examples


def execute(example: DocExample, names: dict | None = None) -> dict:
    """Execute ``example`` in ``names`` (a new namespace if None); the namespace.

    The block is compiled under the page's name, so that a traceback points at the page.
    """
    names = {"__name__": f"docs_{Path(example.page).stem}_example"} if names is None else names
    exec(compile(example.code, example.page if example.page == "README.md" else f"docs/{example.page}", "exec"),
         names)
    return names


def run_example(page: str, heading: str) -> dict:
    """Execute the first ```python block under ``heading`` (a Markdown heading's text) of ``docs/<page>``; its names."""
    under = [example for example in page_examples(page) if example.heading == heading]
    assert under, f"docs/{page}: no python example under a heading {heading!r}"
    return execute(under[0])
