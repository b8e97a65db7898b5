"""Writing an experiment folder's files: JSON with finite numbers only (atomic, per process) and CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from tsigl import jsonio
from tsigl.runfolder import write_atomic


def _jsonable(x: Any) -> Any:
    """Plain JSON values (numpy arrays as lists), non-finite numbers as None: what a results file holds."""
    return jsonio.finite(json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))))


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(_jsonable(obj), indent=2, allow_nan=False))  # _jsonable made it finite


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})

