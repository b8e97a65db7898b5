"""Explicit task registry: name -> (factory, default :class:`TaskConfig`).

A method (:data:`tsigl.tasks.base.METHODS`) is applied on top of a task's config; the end-to-end methods
swap the task's factory for :func:`tsigl.tasks.e2e.make_e2e_task`, everything else keeps the registered one.

:func:`make_task` resolves the task's grasp pool (:func:`tsigl.tasks.grasp_screen.grasp_pool`: each object's
grasps, loaded or generated, screened where the config asks for the screen) before it calls the factory,
which gets it as ``grasps``: the task only reads the pool, so the task modules never import the screen,
which builds a task of its own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from tsigl.tasks.base import END_TO_END_METHODS, TaskConfig, check_method, methods_for_skill, with_method
from tsigl.tasks.config import flatten_settings, setting_names, with_hand
from tsigl.tasks.e2e import make_e2e_task
from tsigl.tasks.methods import PAPER_BUDGET  # noqa: F401  (re-exported: the budgets of the registered tasks)
from tsigl.tasks.episode import HandEpisodes
from tsigl.tasks.grasp_screen import grasp_pool
from tsigl.tasks.skills import (
    SKILL1_GRASP,
    SKILL2_REPOSITION,
    SKILL3_REORIENT,
    SKILL3_REORIENT_EASY,
    make_skill_task,
)

#: ``factory(config, autoreset=..., grasps=...)``: grasps is the pool that :func:`make_task` resolved
TaskFactory = Callable[..., HandEpisodes]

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


def methods_for_task(name: str) -> tuple[str, ...]:
    """The methods that fit task ``name`` (by its skill; see :data:`tsigl.tasks.base.METHOD_SKILLS`)."""
    return methods_for_skill(default_config(name).skill)


def check_task_method(name: str, method: str) -> None:
    """Raise a one-line ``ValueError`` if ``method`` is unknown or does not fit task ``name``."""
    check_method(method)
    valid = methods_for_task(name)
    if method not in valid:
        tasks = [t for t in REGISTRY if method in methods_for_task(t)]
        raise ValueError(f"method {method!r} does not fit task {name!r}; valid methods for it: {', '.join(valid)}"
                         f" ({method!r} fits {', '.join(tasks)})")


def task_config(name: str, method: str | None = None, **overrides: Any) -> TaskConfig:
    """The default config of ``name`` with ``method`` applied, then ``overrides``, by dotted name or name alone
    (``**{"filter.k_max": 500}`` or ``k_max=500``); an unknown setting is a one-line error."""
    cfg = default_config(name)
    if method is not None:
        check_task_method(name, method)
        cfg = with_method(cfg, method)
    overrides = flatten_settings(overrides)
    bad = sorted(set(overrides) - set(setting_names(dotted=False)))
    if bad:
        raise ValueError(f"unknown task setting(s) {', '.join(bad)}; valid settings: {', '.join(setting_names())}")
    if "hand" in overrides:  # the hand's own settings, then the caller's
        cfg = with_hand(cfg, overrides["hand"])
    return dataclasses.replace(cfg, **overrides)


def make_task(name: str, config: TaskConfig | None = None, autoreset: bool = True, **overrides: Any) -> HandEpisodes:
    """Build task ``name`` with ``config`` (default: the registered one, with ``overrides``), its grasp pool
    resolved first (see the module docstring)."""
    factory, default = _lookup(name)
    if config is None:
        config = task_config(name, **overrides)
    elif overrides:
        raise ValueError("pass either config or overrides, not both")
    if not isinstance(config, TaskConfig):  # the error the task's own check gave before the pool was resolved here
        raise TypeError(f"config must be a TaskConfig, got {type(config).__name__}")
    if config.method in END_TO_END_METHODS:
        factory = make_e2e_task
    return factory(config, autoreset=autoreset, grasps=grasp_pool(config))
