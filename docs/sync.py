"""Copy the shipped result tables into the docs: ``python docs/sync.py`` (a test checks they are current).

A page holds ``<!-- include: PATH -->`` ... ``<!-- /include -->``; the lines between become the file PATH
(relative to the repository root, e.g. a ``reference-results/*/table.md`` that ``tsigl experiment``
wrote), its headings moved two levels down so they nest under the page's own. The claims tables are
rewritten by ``tsigl claims --write FILE`` instead.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- include: (\S+) -->\n).*?(<!-- /include -->)", re.S)


def included(path: str) -> str:
    text = (ROOT / path).read_text()
    return "".join("##" + line if line.startswith("#") else line for line in text.splitlines(True)).rstrip() + "\n"


def synced(text: str) -> str:
    return BLOCK.sub(lambda m: m.group(1) + included(m.group(2)) + m.group(3), text)


def main(paths: list[str]) -> None:
    for p in paths or sorted(str(q) for q in (ROOT / "docs").rglob("*.md")):
        text = Path(p).read_text()
        if synced(text) != text:
            Path(p).write_text(synced(text))
            print(f"{p}: tables copied")


if __name__ == "__main__":
    main(sys.argv[1:])
