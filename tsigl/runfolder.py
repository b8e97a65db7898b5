"""A long command's results folder: its settings, each finished unit as it finishes, resume, and errors.

``stress``, ``eval`` and ``best-fixed`` simulate one object after another (``best-fixed``: one object at one
gain level after another), minutes each. An error or a Ctrl-C on the fifth must not throw away the four
before it, and a rerun must not redo them. :class:`ResultsFolder` is the bookkeeping they share:

- ``settings.json``: the command and every setting its results depend on, written before the first unit
  runs (the object list is not one: a resumed run may add or leave out objects);
- ``finished.jsonl``: one line per finished unit, appended and flushed as the unit finishes, so that it
  survives a Ctrl-C, an error in a later unit or a killed process;
- ``result.json``: the command's whole result, written at the end, also after an error or a Ctrl-C, then
  with the finished units only and the others named under ``errors``.

``resume=True`` reads ``finished.jsonl`` back and skips the units it holds; a folder whose settings differ
is refused, naming the fields. Without it, a folder that already holds a run is refused too, so that two
runs never mix in one folder. ``out=None`` keeps nothing (a library caller that wants the result only).

One process writes a folder at a time: :func:`holding` takes a lock on it (``.lock`` inside, an advisory
``flock`` that the system drops when the process ends, so a killed run leaves none behind), and a second
command on the same folder while the first runs is a one-line :class:`FolderInUse`. ``tsigl train``,
``tsigl experiment`` and every command that keeps its results here take it.

A layer of its own, just after the helpers (it writes with :mod:`tsigl.jsonio`), so that every layer that
loops over objects may use it.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from tsigl import jsonio

#: Where a command without ``--out`` keeps its results: ``results/<command>-<time>`` (git-ignored).
RESULTS_ROOT = Path("results")
SETTINGS_FILE, FINISHED_FILE, RESULT_FILE = "settings.json", "finished.jsonl", "result.json"
#: The errors a unit's work raises that are the input's (an object the hand cannot hold, a bad file): the
#: unit is named under ``errors`` and the next one runs. Anything else is a bug and propagates.
USER_ERRORS: tuple[type[Exception], ...] = (ValueError, FileNotFoundError, FileExistsError, KeyError)


#: The lock file :func:`holding` keeps in a folder it writes.
LOCK_FILE = ".lock"
#: The folders this process holds: resolved path -> (file descriptor, depth), so that a command that runs
#: another on the same folder (an experiment's training run) holds it once
_HELD: dict[str, tuple[int, int]] = {}


class FolderInUse(FileExistsError):
    """Another process is writing the folder (:func:`holding`)."""


def _holder(fd: int) -> str:
    """What the lock file open as ``fd`` says holds it."""
    return os.read(fd, 200).decode(errors="replace").strip() or "another process"


def _busy(path: Path, holder: str) -> FolderInUse:
    return FolderInUse(f"{str(path)!r} is being written by {holder}; wait for it to end, or give another --out")


def _lock(fd: int) -> bool:
    try:
        import fcntl
    except ImportError:  # no flock on this system: no lock, as before locks existed
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


@contextlib.contextmanager
def holding(folder: str | os.PathLike, what: str) -> Iterator[Path]:
    """Hold ``folder`` (made if missing) against other processes while the block runs; ``what`` (the command)
    is written into the lock file, for the error another process gets: :class:`FolderInUse`. Re-entrant in
    one process."""
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    key = str(path.resolve())
    if key in _HELD:
        fd, depth = _HELD[key]
        _HELD[key] = (fd, depth + 1)
    else:
        fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        if not _lock(fd):
            holder = _holder(fd)
            os.close(fd)
            raise _busy(path, holder)
        os.ftruncate(fd, 0)
        os.write(fd, f"{what} (pid {os.getpid()})\n".encode())
        _HELD[key] = (fd, 1)
    try:
        yield path
    finally:
        fd, depth = _HELD[key]
        if depth > 1:
            _HELD[key] = (fd, depth - 1)
        else:
            del _HELD[key]
            os.close(fd)  # drops the lock; the file stays, since removing it would race the next holder


def in_use(folder: str | os.PathLike) -> str | None:
    """What holds ``folder`` in another process (the text of its lock file), or None."""
    path = Path(folder)
    f = path / LOCK_FILE
    if not f.is_file() or str(path.resolve()) in _HELD:
        return None
    fd = os.open(f, os.O_RDWR)
    try:
        return None if _lock(fd) else _holder(fd)  # closing the descriptor below drops a lock taken here
    finally:
        os.close(fd)


class ObjectErrors(ValueError):
    """Several objects that cannot run, each with its one-line message; the message is one line per object."""

    def __init__(self, errors: dict[str, str]):
        if not errors:
            raise ValueError("ObjectErrors needs at least one error")
        self.errors = dict(errors)
        super().__init__("\n".join(self.errors.values()))


class Interrupted(KeyboardInterrupt):
    """A Ctrl-C partway: ``result`` is the command's result over the units that finished, and the message
    says where they are kept."""

    def __init__(self, message: str, result: dict[str, Any] | None = None):
        super().__init__(message)
        self.result = result


def error_text(e: BaseException) -> str:
    """An exception's message as the CLI prints it (a ``KeyError``'s without its quotes)."""
    return str(e.args[0]) if e.args else (str(e) or type(e).__name__)


def default_out(command: str) -> Path:
    """A new folder name ``RESULTS_ROOT/<command>-<YYYYmmdd-HHMMSS>`` (``-2``, ``-3`` ... if it is taken)."""
    if not (isinstance(command, str) and command and "/" not in command):
        raise ValueError(f"command must be a plain name, got {command!r}")
    base = RESULTS_ROOT / f"{command}-{time.strftime('%Y%m%d-%H%M%S')}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def _jsonable(x: Any) -> Any:
    """``x`` as it reads back from JSON (tuples as lists, paths as strings), so that settings compare equal."""
    return json.loads(jsonio.dumps(x))


def settings_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """``"field old -> new"`` for every setting that differs (a dict setting by its own fields, ``a.b``)."""
    def text(d: dict[str, Any], k: str) -> str:
        return json.dumps(d[k]) if k in d else "(unset)"

    out = []
    for k in sorted(set(old) | set(new), key=str):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += [f"{k}.{d}" for d in settings_diff(a, b)]
        elif k not in old or k not in new or a != b:
            out.append(f"{k} {text(old, k)} -> {text(new, k)}")
    return out


class ResultsFolder:
    """The results folder ``out`` of ``command`` run with ``settings`` (see the module docstring).

    Made, it only checks (a folder of another run, or of other settings, is refused); :meth:`start` writes
    the settings, :meth:`run` runs the units and keeps each as it finishes, :meth:`finish` writes the
    result."""

    def __init__(self, out: str | os.PathLike | None, command: str, settings: dict[str, Any],
                 resume: bool = False):
        if not isinstance(settings, dict):
            raise ValueError(f"settings must be a dict, got {type(settings).__name__}")
        self.path = None if out is None else Path(out)
        self.command, self.settings = command, _jsonable(settings)
        self.finished: dict[str, Any] = {}
        self.errors: dict[str, str] = {}
        self.interrupted = False
        self.resumed = 0
        self._held: contextlib.ExitStack | None = None
        if self.path is not None:
            self._check(bool(resume))

    def _check(self, resume: bool) -> None:
        p = self.path
        if p.exists() and not p.is_dir():
            raise FileExistsError(f"--out {str(p)!r} is a file, not a folder")
        holder = in_use(p) if p.is_dir() else None
        if holder is not None:
            raise _busy(p, holder)
        f = p / SETTINGS_FILE
        if not f.is_file():
            return  # a new folder (resume or not): nothing to skip
        try:
            stored = json.loads(f.read_text())
        except json.JSONDecodeError:
            raise ValueError(f"{f} is not the settings file of a tsigl run (malformed JSON)") from None
        if not resume:
            raise FileExistsError(f"{str(p)!r} already holds a {stored.get('command', '?')} run; add --resume to "
                                  "continue it, or give another --out")
        if stored.get("command") != self.command:
            raise ValueError(f"{str(p)!r} holds a {stored.get('command')!r} run, not a {self.command!r} one; "
                             "give another --out")
        diff = settings_diff(stored.get("settings", {}), self.settings)
        if diff:
            raise ValueError(f"{str(p)!r} was made under other settings, so its results cannot be resumed: "
                             f"{'; '.join(diff)}; rerun with those settings, or give another --out")
        self.finished = self._read_finished()
        self.resumed = len(self.finished)

    def _read_finished(self) -> dict[str, Any]:
        f = self.path / FINISHED_FILE
        done: dict[str, Any] = {}
        if f.is_file():
            for line in f.read_text().splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut short by a killed process: that unit runs again
                if isinstance(rec, dict) and "key" in rec:
                    done[rec["key"]] = rec.get("result")
        return done

    def start(self) -> None:
        """Make the folder, hold it until :meth:`finish` (:func:`holding`) and write its settings (kept as they
        are when resuming)."""
        if self.path is None:
            return
        if self._held is None:
            self._held = contextlib.ExitStack()
            self._held.enter_context(holding(self.path, f"tsigl {self.command}"))
        f = self.path / SETTINGS_FILE
        if not f.exists():
            write_atomic(f, jsonio.dumps({"command": self.command, "settings": self.settings}, indent=2) + "\n")
        done = self.path / FINISHED_FILE
        if done.is_file() and done.stat().st_size and not done.read_bytes().endswith(b"\n"):
            with open(done, "a") as fh:  # a line cut short by a killed process: the next one starts on its own
                fh.write("\n")

    def save(self, key: str, result: Any) -> None:
        """Keep ``key``'s ``result``: one line of ``finished.jsonl``, flushed to disk before the next unit runs."""
        self.finished[key] = _jsonable(result)
        self.errors.pop(key, None)
        if self.path is None:
            return
        with open(self.path / FINISHED_FILE, "a") as f:
            f.write(jsonio.dumps({"key": key, "result": result}) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def run(self, keys: Iterable[str], work: Callable[[str], Any],
            skipped: Callable[[str], None] | None = None) -> dict[str, Any]:
        """``work(key)`` for every key not finished yet, each result kept as it comes; ``skipped(key)`` is told
        of each finished one. With a folder, a user error (:data:`USER_ERRORS`) names the key under
        ``errors`` and the next key runs; without one it propagates, as it would without this class (a
        caller that keeps nothing gets no partial result to mistake for a whole one). A Ctrl-C stops the
        loop (:meth:`finish` then raises :class:`Interrupted`); anything else propagates, the finished
        units kept. Returns the results of the finished keys, in order."""
        out: dict[str, Any] = {}
        for key in keys:
            if key in self.finished:
                out[key] = self.finished[key]
                if skipped is not None:
                    skipped(key)
                continue
            try:
                result = work(key)
            except USER_ERRORS as e:
                if self.path is None:
                    raise
                self.errors[key] = error_text(e)
                continue
            except KeyboardInterrupt:
                self.errors[key] = "interrupted"
                self.interrupted = True
                break
            self.save(key, result)
            out[key] = self.finished[key]
        return out

    def where(self) -> str:
        """Where the finished units are, in words (for a message after an error or a Ctrl-C)."""
        n = len(self.finished)
        if self.path is None:
            return f"{n} finished unit(s) in the result"
        return (f"{n} finished result(s) kept in {self.path} ({FINISHED_FILE}, {RESULT_FILE}); "
                f"--out {self.path} --resume runs the rest")

    def finish(self, result: dict[str, Any]) -> dict[str, Any]:
        """``result`` with the failed units under ``errors`` (if any), written to ``result.json``; after a
        Ctrl-C, raises :class:`Interrupted` carrying it."""
        if self.errors:
            result = {**result, "errors": dict(self.errors)}
        if self.path is not None:
            self.path.mkdir(parents=True, exist_ok=True)
            write_atomic(self.path / RESULT_FILE, jsonio.dumps(result, indent=2) + "\n")
        if self._held is not None:
            self._held.close()
            self._held = None
        if self.interrupted:
            raise Interrupted(self.where(), result)
        return result


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader (or a Ctrl-C) never sees half a file; the temporary file is
    per process, since two calls may share a folder."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


__all__ = ["FINISHED_FILE", "RESULTS_ROOT", "RESULT_FILE", "SETTINGS_FILE", "USER_ERRORS", "Interrupted",
           "ObjectErrors", "ResultsFolder", "default_out", "error_text", "settings_diff", "write_atomic"]
