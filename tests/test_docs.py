"""The README and docs/ hold together: every relative link lands on a file (and, into our own
pages, on a heading), the README stays a five-minute read, and docs/cli.md names every option
of every `agbot` command."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from agbot.cli import build_parser

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
README_MAX_LINES = 150

_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^```.*?^```", re.M | re.S)


def _links(text: str) -> list[str]:
    """The link targets of a Markdown text, outside code blocks and inline code."""
    prose = _FENCE.sub("", text)
    prose = re.sub(r"`[^`\n]*`", "", prose)
    return _LINK.findall(prose)


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(text: str) -> set[str]:
    seen: dict[str, int] = {}
    for line in _FENCE.sub("", text).splitlines():
        if m := re.match(r"#{1,6}\s+(.*)", line):
            slug = _slug(m.group(1))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
    return {s if k == 0 else f"{s}-{k}" for s, n in seen.items() for k in range(n)}


def test_links_and_slugs_are_read_as_github_does() -> None:
    text = (
        "# A `b`, c (d)\n## A `b`, c (d)\n```\n# not a heading [x](nope.md)\n```\n"
        "see [y](y.md#a-b-c-d) `[z](z.md)`\n"
    )
    assert _anchors(text) == {"a-b-c-d", "a-b-c-d-1"}
    assert _links(text) == ["y.md#a-b-c-d"]


def _broken(page: Path) -> list[str]:
    bad = []
    for target in _links(page.read_text()):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, mailto: ...: not ours to check
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        rel = dest.relative_to(REPO).as_posix() if dest.is_relative_to(REPO) else str(dest)
        if not dest.exists():
            bad.append(f"{target}: no file {rel}")
            continue
        if anchor and dest.suffix == ".md" and anchor not in _anchors(dest.read_text()):
            bad.append(f"{target}: no heading #{anchor} in {rel}")
    return bad


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_lands(page: Path) -> None:
    assert _broken(page) == []


def test_the_readme_is_a_five_minute_read() -> None:
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_cli_doc_names_every_command_and_option() -> None:
    text = (REPO / "docs" / "cli.md").read_text()
    sections = re.split(r"^## ", text, flags=re.M)
    missing = []
    for name, parser in _commands().items():
        section = next((s for s in sections if s.startswith(f"`agbot {name}`")), None)
        if section is None:
            missing.append(f"agbot {name}")
            continue
        for action in parser._actions:
            missing += [
                f"agbot {name} {o}"
                for o in action.option_strings
                if o.startswith("--") and o != "--help" and f"`{o}`" not in section
            ]
    assert missing == []


def test_architecture_quotes_the_contracts_as_they_are() -> None:
    """docs/architecture.md quotes pyproject.toml's import-linter section word for word."""
    lines = (REPO / "pyproject.toml").read_text().splitlines()
    start = lines.index("[tool.importlinter]")
    end = next(
        (
            k
            for k in range(start + 1, len(lines))
            if lines[k].startswith("[") and "tool.importlinter" not in lines[k]
        ),
        len(lines),
    )
    contracts = "\n".join(lines[start:end]).rstrip()
    assert contracts in (REPO / "docs" / "architecture.md").read_text()
