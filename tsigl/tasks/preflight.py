"""Every object of a command, checked before anything is simulated: :func:`check_objects`.

Why: a command that loops over objects (``stress``, ``eval``, ``best-fixed``) used to meet an object it
cannot run only at its turn: a list whose third object the hand cannot hold stopped minutes in, after the
work on the first two. So each object is made ready first, exactly as the task will use it: its file
parsed, its grasps loaded or generated, and, where the task config screens grasps, its screen read or run
(:func:`tsigl.tasks.grasp_screen.task_grasps`, the call that resolves a task's grasp pool in
:func:`tsigl.tasks.registry.make_task`). Both are cached, so that call then reads them. Every object that
fails is named, one line each, in one error.
"""

from __future__ import annotations

from typing import Any

from tsigl.objects import object_label, resolve_objects
from tsigl.runfolder import ObjectErrors, error_text
from tsigl.tasks.grasp_screen import screen_cached, task_grasps
from tsigl.tasks.grasps import grasps_cached
from tsigl.tasks.registry import task_config

#: The errors that are an object's own (a bad file, an object the hand cannot hold); any other exception of
#: a check (a catalog object without grasps, say) is a bug and propagates.
OBJECT_ERRORS: tuple[type[Exception], ...] = (ValueError, FileNotFoundError)


def check_objects(task: str, objects: str | list[str] | tuple[str, ...], method: str | None = None,
                  progress: bool = False, **task_overrides: Any) -> tuple[str, ...]:
    """Resolve ``objects`` (as :func:`tsigl.objects.resolve_objects`) and get each one's grasps ready for
    ``task`` under ``method`` with ``task_overrides`` (see the module docstring). Returns the identifiers;
    raises :class:`~tsigl.runfolder.ObjectErrors` naming every object that failed, after checking all of
    them. A bad task, method or setting is no object's fault: it raises as the task config does.
    ``progress`` shows a bar (stderr) over the objects whose grasps or screen have to be made."""
    if isinstance(objects, str):
        entries = [n.strip() for n in objects.split(",") if n.strip()]
    elif isinstance(objects, (list, tuple)):
        entries = list(objects)
    else:
        raise ValueError(f"objects must be a comma-separated string or a sequence of names, got {objects!r}")
    if not entries:
        raise ValueError("no object names given")
    if "objects" in task_overrides:
        raise ValueError("give the objects as objects=, not as a task setting")
    cfg = task_config(task, method=method, **task_overrides)
    # (position in the list, key) -> message: the errors come out in the list's order, whichever check found them
    errors: dict[tuple[tuple[int, int], str], str] = {}
    where: dict[str, tuple[int, int]] = {}  # identifier -> (its entry's position, its own): where it is first named
    for i, entry in enumerate(entries):  # each file parsed on its own, so that one bad file does not hide the next
        try:
            for obj in resolve_objects([entry]):
                where.setdefault(obj, (i, len(where)))
        except OBJECT_ERRORS as e:
            errors[((i, -1), str(entry))] = error_text(e)
    resolved = list(where)
    slow = [o for o in resolved if not _ready(o, cfg)]
    from tqdm import tqdm

    with tqdm(total=len(slow), unit="object", dynamic_ncols=True, leave=False,
              disable=not progress or not slow) as bar:
        for obj in resolved:
            if obj in slow:
                bar.set_description(f"{'grasps + screen' if cfg.grasp_screen else 'grasps'} {object_label(obj)}")
            try:
                task_grasps(obj, cfg)
            except OBJECT_ERRORS as e:
                errors[(where[obj], obj)] = error_text(e)
            if obj in slow:
                bar.update()
    if errors:
        raise ObjectErrors({key: msg for (_, key), msg in sorted(errors.items())})
    return tuple(resolved)


def _ready(obj: str, cfg) -> bool:
    """Whether ``obj``'s grasps (and screen, where ``cfg`` uses it) are on disk: no generation to wait for."""
    return (grasps_cached(obj, cfg.fingers, cfg.grasp_version, cfg.hand)
            and (not cfg.grasp_screen or screen_cached(obj, cfg.fingers, version=cfg.grasp_version, hand=cfg.hand,
                                                        revision=cfg.task_revision)))


__all__ = ["OBJECT_ERRORS", "check_objects"]
