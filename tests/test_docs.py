"""The README and the docs: their local links resolve, and CI runs the README's commands."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
_LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to -."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    return {_anchor(m.group(1)) for m in re.finditer(r"^#+ (.+)$", path.read_text(), re.M)}


def _local_links(path: Path) -> list[str]:
    return [t for t in _LINK.findall(path.read_text()) if not re.match(r"[a-z]+:", t)]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_local_links_resolve(doc):
    links = _local_links(doc)
    assert doc != ROOT / "README.md" or links, "the README links to its pictures and docs"
    for target in links:
        file, _, anchor = target.partition("#")
        dest = (doc.parent / file).resolve() if file else doc
        assert dest.is_file(), f"{doc.name}: link {target!r}: no file {dest}"
        if anchor:
            assert anchor in _anchors(dest), f"{doc.name}: link {target!r}: no such heading"


def test_anchor_rule():
    assert _anchor("Landmarks (RGB)") == "landmarks-rgb"
    assert _anchor("Pipeline end to end") == "pipeline-end-to-end"


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.+?)\n```", readme, re.S)
    assert len(blocks) == 2, "the README holds exactly two set-up commands"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert blocks[1].strip() in [line.strip() for line in ci]
    assert "ledgepose demo" in blocks[0]
