"""Explicit task registry: name -> (factory, default :class:`TaskConfig`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from tsigl.tasks.base import Task, TaskConfig, with_method
from tsigl.tasks.skills import (
    SKILL1_GRASP,
    SKILL2_REPOSITION,
    SKILL3_REORIENT,
    SKILL3_REORIENT_EASY,
    make_skill_task,
)

TaskFactory = Callable[..., Task]

REGISTRY: dict[str, tuple[TaskFactory, TaskConfig]] = {
    "skill1-grasp": (make_skill_task, SKILL1_GRASP),
    "skill2-reposition": (make_skill_task, SKILL2_REPOSITION),
    "skill3-reorient": (make_skill_task, SKILL3_REORIENT),
    "skill3-reorient-easy": (make_skill_task, SKILL3_REORIENT_EASY),
}


def task_names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def _lookup(name: str) -> tuple[TaskFactory, TaskConfig]:
    if name not in REGISTRY:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(REGISTRY)}")
    return REGISTRY[name]


def default_config(name: str) -> TaskConfig:
    return _lookup(name)[1]


def task_config(name: str, method: str | None = None, **overrides: Any) -> TaskConfig:
    """The default config of ``name`` with ``method`` applied, then ``overrides`` (unknown fields raise)."""
    cfg = default_config(name)
    if method is not None:
        cfg = with_method(cfg, method)
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    bad = sorted(set(overrides) - fields)
    if bad:
        raise ValueError(f"unknown TaskConfig fields {bad}; valid fields: {', '.join(sorted(fields))}")
    return dataclasses.replace(cfg, **overrides)


def make_task(name: str, config: TaskConfig | None = None, autoreset: bool = True, **overrides: Any) -> Task:
    """Build task ``name`` with ``config`` (default: the registered one, with ``overrides``)."""
    factory, default = _lookup(name)
    if config is None:
        config = task_config(name, **overrides)
    elif overrides:
        raise ValueError("pass either config or overrides, not both")
    return factory(config, autoreset=autoreset)
