"""The documentation holds together: README.md stays a front page, every relative link and
anchor between README.md and docs/ resolves, every page is in README's index, and every test a
page names as checking a claim exists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 300  # a page a newcomer reads in five minutes; the rest is in docs/
_LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_FENCE = re.compile(r"^\s*(```|~~~)")
_TEST_REF = re.compile(r"\btest/(test_\w+\.py)::(\w+)")


def pages() -> list[Path]:
    return [ROOT / "README.md", ROOT / "bags" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _prose_lines(path: Path) -> list[str]:
    """The file's lines outside fenced code blocks (a link in a shell example is not a link)."""
    lines, fenced = [], False
    for line in path.read_text().splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            lines.append(line)
    return lines


def github_anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces -> '-'."""
    text = re.sub(r"<[^>]+>", "", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every anchor of a page, GitHub's numbering of repeated headings included."""
    seen: dict[str, int] = {}
    found: set[str] = set()
    for line in _prose_lines(path):
        match = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not match:
            continue
        slug = github_anchor(match.group(1))
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        found.add(slug if count == 0 else f"{slug}-{count}")
    return found


def links(path: Path) -> list[str]:
    return [target for line in _prose_lines(path) for target in _LINK.findall(line)]


def test_readme_is_a_front_page() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_and_anchor_resolves(page: Path) -> None:
    broken = []
    for target in links(page):
        if re.match(r"^[a-z]+:", target):  # http:, https:, mailto:: not checked offline
            continue
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        if not dest.exists():
            broken.append(f"{target}: no file {dest.relative_to(ROOT)}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading with anchor #{anchor} in {dest.name}")
    assert not broken, f"{page.relative_to(ROOT)}: " + "; ".join(broken)


def test_every_docs_page_is_in_the_readme_index() -> None:
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in links(ROOT / "README.md")}
    missing = [p.name for p in sorted((ROOT / "docs").glob("*.md")) if p.resolve() not in linked]
    assert not missing, f"docs pages README.md does not link: {missing}"


def _test_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {node.name for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.name.startswith("test")}


def test_every_test_a_page_names_exists() -> None:
    missing = []
    for page in pages():
        for file_name, test_name in _TEST_REF.findall(page.read_text()):
            test_file = ROOT / "test" / file_name
            if not test_file.exists() or test_name not in _test_names(test_file):
                missing.append(f"{page.name}: test/{file_name}::{test_name}")
    assert not missing, f"named tests that do not exist: {missing}"


def test_anchor_rule_matches_github() -> None:
    assert github_anchor("The fault matrix") == "the-fault-matrix"
    assert github_anchor("Beyond the paper: a stop from any phase") == (
        "beyond-the-paper-a-stop-from-any-phase")
    assert github_anchor("`make bench`: the one-process loop") == "make-bench-the-one-process-loop"
    assert github_anchor("DDS, SROS2 & loopback") == "dds-sros2--loopback"
