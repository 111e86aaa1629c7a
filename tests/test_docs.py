"""The documents' house rules: the README and the model card stay short, their prose lines readable, and
every relative link in docs/ and the README points at a file that exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHORT = ("README.md", "policies/pretrained/MODEL_CARD.md")


def prose_lines(text: str) -> list[str]:
    """The lines outside fenced code blocks and tables."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and not line.startswith("|"):
            out.append(line)
    return out


def test_prose_lines_skip_code_and_tables():
    assert prose_lines("a\n```\nlong code\n```\n| t | t |\nb") == ["a", "b"]


@pytest.mark.parametrize("name", SHORT)
def test_short_documents_stay_short(name):
    text = (ROOT / name).read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    long = [line for line in prose_lines(text) if len(line) > 120]
    assert not long, f"{name}: prose lines over 120 characters: {long[:3]}"


@pytest.mark.parametrize(
    "doc", sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md")) + list(SHORT)
)
def test_relative_links_resolve(doc):
    path = ROOT / doc
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text(encoding="utf-8")):
        if "://" in target:
            continue
        assert (path.parent / target).exists(), f"{doc}: broken link {target}"
