"""Strict JSON for everything tsigl writes: non-finite floats become null.

Python's ``json`` writes NaN and Infinity as bare tokens that no other JSON parser accepts (jq, JavaScript,
most JSON libraries). A NaN here always means "no data" (a success rate before any goal ended, the error of
an env after its drop), which is what null says. Readers that need floats back use ``dtype=float``
(``np.array([None], dtype=float)`` is NaN) or treat None as missing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def finite(x: Any) -> Any:
    """``x`` with every NaN or infinite float replaced by None (recursively through dicts, lists, tuples)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite(v) for v in x]
    return x


def dumps(obj: Any, **kw: Any) -> str:
    """``json.dumps`` of :func:`finite` ``(obj)``, refusing any non-finite number that is left; objects JSON
    cannot hold go through ``kw["default"]`` (``str`` unless given)."""
    kw.setdefault("default", str)
    return json.dumps(finite(obj), allow_nan=False, **kw)


def _refuse(token: str) -> Any:
    raise ValueError(f"non-standard JSON token {token}")


def loads_strict(text: str) -> Any:
    """``json.loads`` that refuses NaN, Infinity and -Infinity, as a strict parser does (ValueError)."""
    return json.loads(text, parse_constant=_refuse)


def read_jsonl(path: str | Path, missing_ok: bool = False) -> list[Any]:
    """The objects of a JSON-lines file (``metrics.jsonl``), one per non-blank line; ``[]`` for a missing
    file when ``missing_ok`` (a run before its first iteration), else FileNotFoundError."""
    path = Path(path)
    if missing_ok and not path.exists():
        return []
    return [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()]
