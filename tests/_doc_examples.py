"""The Python examples of the documentation pages, run as the tests' own code (so that the docs show tested code)."""

import re
from pathlib import Path

DOCS = Path(__file__).parents[1] / "docs"


def run_example(page: str, heading: str) -> dict:
    """Execute the first ```python block under ``heading`` (a Markdown heading's text) of ``docs/<page>``; its names.

    The block is compiled under the page's name, so that a traceback points at the page.
    """
    text = (DOCS / page).read_text()
    section = re.search(rf"^#+ {re.escape(heading)}\n(.*?)(?=^#+ |\Z)", text, re.M | re.S)
    assert section, f"docs/{page} has no heading {heading!r}"
    block = re.search(r"^```python\n(.*?)^```", section.group(1), re.M | re.S)
    assert block, f"docs/{page}, {heading!r}: no python example"
    names = {"__name__": f"docs_{Path(page).stem}_example"}
    exec(compile(block.group(1), f"docs/{page}", "exec"), names)
    return names
