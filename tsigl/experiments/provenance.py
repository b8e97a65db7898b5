"""Provenance of an experiment folder: ``meta.json`` (one session per call) and what shapes the numbers.

:func:`versions` records python, the CPU (:func:`cpu_model`, with the vector extensions that change the
rounding), tsigl and its libraries; :func:`_update_meta` and :func:`finish_meta` write ``meta.json`` under
a file lock, so two calls that share a folder (one per core) keep each other's sessions.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tsigl.experiments.files import _write_json

try:
    import fcntl
except ImportError:  # no advisory file locks on this platform: calls on one folder should then not overlap
    fcntl = None


SIMD_FLAGS: tuple[str, ...] = ("avx512f", "avx2", "fma", "neon", "asimd")
"""CPU features whose presence changes which code paths numpy, MuJoCo and torch take, and so the rounding."""


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name and its vector extensions among :data:`SIMD_FLAGS`, from ``/proc/cpuinfo``
    (or the text given); the platform's processor string where that file is missing."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return platform.processor() or "unknown"
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, val = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), val.strip())  # the first core's entry stands for all
    name = fields.get("model name") or fields.get("Model") or fields.get("CPU part") or platform.processor()
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    simd = [f for f in SIMD_FLAGS if f in flags]
    return f"{name or 'unknown'} ({' '.join(simd) or 'no listed SIMD'})"


def versions() -> dict[str, str]:
    """What shapes the numbers, besides the code: python, the machine's CPU, tsigl and its libraries."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform(), "cpus": str(os.cpu_count()),
           "cpu": cpu_model()}
    for pkg in ("tsigl", "numpy", "mujoco", "torch", "rsl-rl-lib", "gymnasium-robotics", "daqp", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def _update_meta(out: Path, change: Callable[[dict[str, Any]], dict[str, Any]]) -> dict[str, Any]:
    """Write ``out/meta.json`` as ``change`` makes it from the file's content now ({} if none); return it.

    Two calls may share a folder, one per core: the read and the write happen under an exclusive lock on
    ``out/.meta.lock`` (where the platform has ``fcntl``), so neither overwrites what the other wrote between.
    """
    meta_path = out / "meta.json"
    with open(out / ".meta.lock", "a") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        meta = change(json.loads(meta_path.read_text()) if meta_path.exists() else {})
        _write_json(meta_path, meta)
    return meta


def finish_meta(out: Path, meta: dict[str, Any], session: dict[str, Any]) -> dict[str, Any]:
    """Write ``out/meta.json`` at the end of a call: ``meta`` marked done, with ``session`` (this call's) closed.

    Each side-by-side call read meta.json when it started, so writing back its own copy would drop the
    sessions another added since: the sessions are taken from the file as it is now, this call's entry
    replaced in place. The folder's command and status become this call's, since its summary.json and
    table.md are the ones now on disk.
    """
    def closed(now: dict[str, Any]) -> dict[str, Any]:
        sessions = list(now.get("sessions", meta["sessions"]))
        mine = [i for i, s in enumerate(sessions)
                if s.get("start") == session["start"] and s.get("command") == session["command"]]
        if mine:
            sessions[mine[-1]] = session
        else:
            sessions.append(session)
        return {**meta, "start": now.get("start", meta["start"]), "sessions": sessions, "status": "done",
                "end": session["end"], "wall_s": round(sum(s.get("wall_s", 0) for s in sessions), 1)}

    return _update_meta(out, closed)


# ---- which task a result ran ------------------------------------------------------------------------
def _version_in(d: Any, key: str = "grasp_version") -> int | None:
    """The first ``key`` (``grasp_version``, ``task_revision``) recorded anywhere in a JSON value, or None."""
    if isinstance(d, dict):
        if isinstance(d.get(key), int) and not isinstance(d.get(key), bool):
            return d[key]
        items = d.values()
    elif isinstance(d, list):
        items = d
    else:
        return None
    for v in items:
        found = _version_in(v, key)
        if found is not None:
            return found
    return None


def _record_of(root: Path, src: str) -> Any:
    """The JSON that says which task made ``src`` (a path relative to ``root``): a training run's
    ``config.json`` for a file in its folder, else the file itself; None where neither reads as JSON."""
    path = root / src
    run = next((p for p in [path.parent, *path.parents] if (p / "config.json").is_file() and p != root), None)
    target = run / "config.json" if run is not None else path
    if target.suffix != ".json" or not target.is_file():
        return None
    try:
        return json.loads(target.read_text())
    except (OSError, ValueError):
        return None


def grasp_versions(root: str | Path, sources: tuple[str, ...]) -> list[int]:
    """The grasp versions of the tasks that made ``sources`` (paths relative to ``root``), sorted. A file in a
    training run's folder is that run's (its ``config.json``); another JSON file is the first
    ``grasp_version`` it records. Files written before grasp versions existed record none: version 1."""
    return _versions_in([_record_of(Path(root), src) for src in sources])


def task_revisions(root: str | Path, sources: tuple[str, ...]) -> list[int]:
    """The revisions of their skill's preset (``TaskConfig.task_revision``) that the tasks that made ``sources``
    were, sorted, read as :func:`grasp_versions` reads the grasp versions. Records made before revisions
    existed hold none: revision 1."""
    return _versions_in([_record_of(Path(root), src) for src in sources], "task_revision")


def method_revisions(root: str | Path, sources: tuple[str, ...], current: dict[str, int]) -> list[str]:
    """``"METHOD rN"`` for each revision of a method that ``sources`` ran, of the methods whose definition has
    changed (``current``: method -> its revision now, only those above 1), sorted. A record that names a
    method but no ``method_revision`` was written before revisions existed: revision 1."""
    return _revisions_in([_record_of(Path(root), src) for src in sources], current)


def source_label(root: str | Path, sources: tuple[str, ...], current: dict[str, int]) -> str:
    """:func:`task_label` of ``sources``' grasp versions and method revisions, each source read once."""
    records = [_record_of(Path(root), src) for src in sources]
    return task_label(_versions_in(records), _revisions_in(records, current), _versions_in(records, "task_revision"))


def _versions_in(records: list[Any], key: str = "grasp_version") -> list[int]:
    """The ``key`` values the records hold, sorted; a record that holds none (or none read) counts as 1."""
    return sorted({_version_in(record, key) or 1 for record in records})


def _revisions_in(records: list[Any], current: dict[str, int]) -> list[str]:
    found = {(rec["method"], int(rec.get("method_revision", 1))) for rec in records
             if isinstance(rec, dict) and rec.get("method") in current}
    return [f"{m} r{n}" for m, n in sorted(found)]


def task_label(versions: list[int], revisions: list[str] = (), task_revisions: list[int] = ()) -> str:
    """``"grasps v1"``, ``"grasps v1, v2"``, ``"grasps v2; tsigl-safe r2"``, ``"grasps v2; task r2"``; ""
    where nothing was read. A task revision is named once a source is of a revision after the first."""
    label = f"grasps {', '.join(f'v{v}' for v in versions)}" if versions else ""
    tasks = f"task {', '.join(f'r{v}' for v in task_revisions)}" if any(v > 1 for v in task_revisions) else ""
    return "; ".join(x for x in (label, tasks, ", ".join(revisions)) if x)
