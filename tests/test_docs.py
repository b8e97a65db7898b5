"""The docs hold the shipped tables as they are, every relative link resolves, and the README stays short."""

import re
from pathlib import Path

import pytest
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")


def _sync():
    return load_script("docs/sync.py")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_included_tables_are_current_and_links_resolve(page):
    text = page.read_text()
    assert _sync().synced(text) == text, f"{page.name}: stale tables, run `python docs/sync.py`"
    for target, _ in LINK.findall(text):
        if "://" in target:
            continue  # web links
        assert (page.parent / target).exists(), f"{page.name}: broken link {target}"
    assert "SPEC" not in text


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_bytes()) <= 10 * 1024
