"""The grasp screen: a cached grasp is used only if the harshest constant action does not drop it.

Why: the drops that were left under ``tsigl-safe`` (12 in 10⁶ skill-2 stress env-steps, 11 on the mustard
bottle) came from a few grasps, not from the filter. In this screen (``python -m tsigl.tasks.grasp_screen
table``), K_max through the paper's filter dropped the bottle 1, 7, 0 and 106 times on its four grasps, and
four of the eight objects never, on any grasp (docs/findings/safe-filter.md). No static measure of a grasp
separated them: the thumb's distance to its THJ4 limit did not, and neither did the angle between FTODG's
grasp force and the sensed contact normal. So the screen measures what matters directly.

The screen, per object and finger set: every cached grasp of it gets ``envs_per_grasp`` envs of the skill's
task preset (skill 2 for three fingers, skill 3 for four), with the physics randomization on; all gains
are held at K_max (action +1) through ``method``'s filter (the paper's) for ``steps`` control steps, goals
and autoreset as in training. A grasp that drops the object even once is left out of the pool. The result,
per grasp the drops and the goals reached and ended, is cached beside the grasps (a JSON file whose name
hashes the grasp file and every setting of the screen, the whole task config included) and shipped for the
catalog's objects; an object from a JSON file is screened on first use, as its grasps are generated. A
change to the screen's task (a new TaskConfig field, a new default; settings it cannot read,
NOT_IN_SCREEN_HASH, excepted) renames every screen: then
``python -m tsigl.tasks.grasp_screen refresh`` screens the catalog again into the package (about an hour
on one core), and a test names the screens that are missing.

The screen is a task setting, :attr:`~tsigl.tasks.config.TaskConfig.grasp_screen`, off by default so the
paper's reproduction keeps every grasp; the ``tsigl-safe`` method turns it on. It tests the grasp at the
preset's K_max whatever the task that uses it sets (``--set k_max=...``): it is a property of the grasp and
of the preset's revision (:attr:`~tsigl.tasks.config.TaskConfig.task_revision`), each revision screened at its
own K_max (skill 3: 10 N in revision 1, 25 N in revision 2).

Which grasps a task starts from is decided here, before the task is built: :func:`grasp_pool` gives a
config's pool (:func:`task_grasps` per object), which :func:`tsigl.tasks.registry.make_task` hands to the
task. The screen runs a task (:mod:`tsigl.tasks.skills`), so it sits above the task modules, and they
never import it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from tsigl.objects import get_object, is_object_file, resolve_objects
from tsigl.tasks.config import (CONTACT_ROW_ADDITIONS, GRASP_VERSION, GRASP_VERSIONS, VERSION_1_FIELDS, TaskConfig,
                                with_hand)
from tsigl.hand.hands import DEFAULT_HAND, hand_description
from tsigl.tasks.grasps import PACKAGED_DIR, GraspSet, cache_dir, finger_sets, grasp_file, load_or_make_grasps
from tsigl.tasks.methods import PAPER_F_D_SCALES, with_method
from tsigl.tasks.skills import SKILL2_REPOSITION, SKILL3_REORIENT, make_skill_task, preset_of_version

#: Task settings left out of the screen's hash, so that adding one did not rename every shipped screen:
#: what the policy observes (the screen holds a constant action, whatever it would observe); and the
#: contact-row settings added after the screens were made, where they are off (a hand's method settings may
#: set them, :func:`tsigl.tasks.config.with_hand`, and then the hash has them).
NOT_IN_SCREEN_HASH: tuple[str, ...] = ("obs_contacts", *CONTACT_ROW_ADDITIONS)

#: Bump when the screen's procedure changes in a way its settings do not show (it is part of the hash).
SCREEN_VERSION = 1


@dataclass(frozen=True)
class ScreenConfig:
    """How hard each grasp is tested."""

    envs_per_grasp: int = 16
    """Envs per cached grasp, each with its own physics draw at every reset."""
    steps: int = 600
    """Control steps (30 s of simulated time at 20 Hz); K_max reaches 14-19 goals per env in them."""
    seed: int = 4242
    """Seed of the screen's task (not one the evaluations or stress runs use)."""
    method: str = "tsigl"
    """The filter the K_max gains go through: the paper's."""
    action: float = 1.0
    """The constant action of every gain: +1 = K_max."""

    def __post_init__(self) -> None:
        for name in ("envs_per_grasp", "steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"screen {name} must be an integer >= 1, got {v!r}")
        if not (isinstance(self.action, (int, float)) and -1.0 <= self.action <= 1.0):
            raise ValueError(f"screen action must lie in [-1, 1], got {self.action!r}")


#: The filter a grasp version's screen holds K_max through. Version 1: the paper's. Version 2's goals ask for
#: so much motion that K_max through the paper's filter drops every grasp of some objects (the cone's 8 in
#: the screen: 3-9 drops each), while through tsigl-safe's contact rows, the method the screen is for, it
#: drops none (``tsigl stress --task skill2-reposition --method tsigl-safe --policy kmax --objects cone
#: --envs 32 --steps 600 --set grasp_screen=false``: 0 drops, goal rate 0.982). The screen is meant to
#: remove the grasps that method's filter cannot hold, so from version 2 it filters as that method does.
SCREEN_METHODS: dict[int, str] = {1: "tsigl", 2: "tsigl-safe"}
assert tuple(SCREEN_METHODS) == GRASP_VERSIONS


def screen_config(version: int = GRASP_VERSION) -> ScreenConfig:
    """The screen of grasp ``version``: the defaults, through :data:`SCREEN_METHODS`' filter."""
    return ScreenConfig(method=SCREEN_METHODS[version])


def _preset(fingers: tuple[str, ...], version: int = GRASP_VERSION, revision: int | None = None):
    """The task preset whose grasps these are, as it was for grasp ``version`` and task ``revision``
    (:attr:`~tsigl.tasks.config.TaskConfig.task_revision`; None: the preset's own): skill 2 for three fingers,
    skill 3 for four. A revision with another K_max screens at its own: skill 3's revision 2 holds 25 N
    where revision 1 held 10, and the pool a task starts from is its revision's."""
    for preset in (SKILL2_REPOSITION, SKILL3_REORIENT):
        if tuple(fingers) == preset.fingers:  # grasp version 1 has one screen, its one revision's
            return preset_of_version(preset, version, None if version == 1 else revision)
    raise ValueError(f"no task preset screens grasps of fingers {tuple(fingers)}; valid: "
                     f"{SKILL2_REPOSITION.fingers}, {SKILL3_REORIENT.fingers}")


def _screen_task_config(object_name: str, fingers: tuple[str, ...], cfg: ScreenConfig, n_envs: int,
                        version: int = GRASP_VERSION, hand: str = DEFAULT_HAND, revision: int | None = None):
    # the screen fixes a grasp version's pool once, for every method and revision that starts from it: it
    # holds K_max through the method's filter (its fields for every skill), not through the controller
    # changes a later revision makes in one skill (Method.skill_fields: a heavier thumb, another f_d)
    base = with_method(_preset(fingers, version, revision), cfg.method, per_skill=False)
    return dataclasses.replace(with_hand(base, hand), n_envs=n_envs, seed=cfg.seed, objects=(object_name,),
                               threads=1, grasp_screen=False)


def screen_file(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"),
                cfg: ScreenConfig | None = None, version: int = GRASP_VERSION, hand: str = DEFAULT_HAND,
                revision: int | None = None) -> str:
    """The file name of the screen of ``object_name``'s default grasps of grasp ``version`` in ``hand``, for
    task ``revision`` (None: the preset's own): it hashes the grasp file, the screen's settings and the task it
    runs, so a change to any of them screens again."""
    cfg = cfg or screen_config(version)
    grasps = grasp_file(object_name, fingers, version, hand)
    task = _screen_task_config(object_name, tuple(fingers), cfg, 1, version, hand, revision).flat_dict()
    if task["hand"] != DEFAULT_HAND:  # the grasp file names the hand (and hashes its files): not its path
        task["hand"] = hand_description(hand).name
    for k in ("n_envs", "objects", "threads"):  # what the screen sets per object; the grasp file names them
        task.pop(k)
    for k in NOT_IN_SCREEN_HASH:
        if k not in CONTACT_ROW_ADDITIONS or task[k] == CONTACT_ROW_ADDITIONS[k]:
            task.pop(k)
    # fields added after the first screens were shipped: at the value every screen of before ran, a screen's
    # task hashes without them, so that those screens keep their names (the hand: every screen was the Shadow Hand's)
    for k, before in {**VERSION_1_FIELDS, "hand": DEFAULT_HAND, **PAPER_F_D_SCALES}.items():
        if task[k] == before:
            task.pop(k)
    blob = json.dumps([SCREEN_VERSION, grasps, dataclasses.asdict(cfg), task], sort_keys=True, default=str)
    return f"screen-{grasps.removesuffix('.npz')}-{hashlib.sha1(blob.encode()).hexdigest()[:10]}.json"


def run_screen(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"),
               cfg: ScreenConfig | None = None, progress: bool | None = None,
               version: int = GRASP_VERSION, hand: str = DEFAULT_HAND, revision: int | None = None) -> dict[str, Any]:
    """Screen every cached grasp of ``object_name`` (see the module docstring). Returns per grasp (in the
    grasp file's order) ``drops``, ``goals_reached`` and ``goals_ended``, and ``kept``, the indices of the
    grasps without a drop."""
    from tqdm import tqdm

    cfg = cfg or screen_config(version)
    fingers = tuple(fingers)
    gs = load_or_make_grasps(object_name, fingers, version=version, description=hand)
    k = len(gs)
    screen_task = _screen_task_config(object_name, fingers, cfg, k * cfg.envs_per_grasp, version, hand, revision)
    # its pool is every cached grasp (the screen's task does not screen): grasp_pool gives it as for any task
    task = make_skill_task(screen_task, grasps=grasp_pool(screen_task))
    try:
        # every env keeps one (object, grasp) for its lifetime, and the pool spreads one object's grasps evenly
        env_grasp = np.array([int(np.flatnonzero((gs.qpos == q).all(1))[0]) for q in task.grasp_qpos])
        drops, reached, ended = np.zeros(k, int), np.zeros(k, int), np.zeros(k, int)
        actions = np.full((task.n, task.num_actions), float(cfg.action))
        task.reset()
        label = get_object(object_name).name
        for _ in tqdm(range(cfg.steps), desc=f"grasp screen {label}", unit="step", leave=False,
                      disable=(None if progress is None else not progress)):
            info = task.step(actions).info
            np.add.at(drops, env_grasp, info["drop"])
            np.add.at(reached, env_grasp, info["success"])
            np.add.at(ended, env_grasp, info["success"] | info["drop"] | info["timeout"])
    finally:
        task.close()
    return {"object": object_name, "fingers": list(fingers), "grasp_file": grasp_file(object_name, fingers, version, hand),
            "config": dataclasses.asdict(cfg), "drops": drops.tolist(), "goals_reached": reached.tolist(),
            "goals_ended": ended.tolist(), "kept": [int(i) for i in np.flatnonzero(drops == 0)]}


def load_or_run_screen(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"),
                       cfg: ScreenConfig | None = None, version: int = GRASP_VERSION,
                       hand: str = DEFAULT_HAND, revision: int | None = None) -> dict[str, Any]:
    """The cached screen of ``object_name``'s grasps (the package's, else ``cache_dir()``'s), run on first use."""
    cfg = cfg or screen_config(version)
    name = screen_file(object_name, fingers, cfg, version, hand, revision)
    for path in (cache_dir() / name, PACKAGED_DIR / name):
        if path.exists():
            return json.loads(path.read_text())
    res = run_screen(object_name, fingers, cfg, version=version, hand=hand, revision=revision)
    path = cache_dir() / name
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # two processes screening at once never share one
    tmp.write_text(json.dumps(res, indent=1) + "\n")
    os.replace(tmp, path)
    return res


def screen_cached(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"),
                  cfg: ScreenConfig | None = None, version: int = GRASP_VERSION, hand: str = DEFAULT_HAND,
                  revision: int | None = None) -> bool:
    """Whether the screen of ``object_name``'s grasps is on disk (cache or package), i.e. whether
    :func:`load_or_run_screen` reads it instead of running it (minutes for an object from a file)."""
    name = screen_file(object_name, fingers, cfg, version, hand, revision)
    return (cache_dir() / name).exists() or (PACKAGED_DIR / name).exists()


def screened_grasps(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"),
                    cfg: ScreenConfig | None = None, task=None, version: int | None = None) -> GraspSet:
    """The cached grasps of ``object_name`` that pass the screen. None passing is an error: a one-line
    ``ValueError`` for an object from a file (a user's object the hand cannot hold), which names what the
    user can try (:func:`what_to_try`, for the task config ``task`` where given), a ``RuntimeError`` (a
    bug) for a catalog object."""
    version = version if version is not None else getattr(task, "grasp_version", GRASP_VERSION)
    hand = getattr(task, "hand", DEFAULT_HAND)
    revision = getattr(task, "task_revision", None)
    gs = load_or_make_grasps(object_name, fingers, version=version, description=hand)
    res = load_or_run_screen(object_name, fingers, cfg, version, hand, revision)
    kept = res["kept"]
    if not kept:
        what = (f"object {get_object(object_name).name!r} ({object_name}): every one of its {len(gs)} grasps "
                f"dropped it under the grasp screen (K_max through the paper's filter; drops per grasp "
                f"{res['drops']}), so no grasp is safe to start from")
        if not is_object_file(object_name):
            raise RuntimeError(what)
        raise ValueError(f"{what}. To try: {what_to_try(object_name, tuple(fingers), task)}")
    return GraspSet(gs.object_name, gs.fingers, gs.qpos[kept], [gs.objects[i] for i in kept], gs.spring_ref[kept],
                    hand=gs.hand)


def what_to_try(object_name: str, fingers: tuple[str, ...] = ("th", "ff", "mf"), task=None) -> str:
    """What may hold an object whose every grasp the screen rejected, in words, as far as each applies to
    the task config ``task`` (None: any task of these fingers): the grasps without the screen, there with
    a lower K_max (the screen itself holds its preset's K_max whatever the task sets, so a lower K_max with
    the screen on changes nothing), the other finger set where the skill has one, a higher friction."""
    fingers = tuple(fingers)
    preset = _preset(fingers, getattr(task, "grasp_version", GRASP_VERSION), getattr(task, "task_revision", None))
    unit = "N/m" if preset.skill == "reposition" else "N"
    method = getattr(task, "method", None)
    rest = f"; {method}'s other settings stay" if method and method != "tsigl" else ""
    tries = [f"its grasps unscreened (--set grasp_screen=false{rest}), with a lower K_max where they drop "
             f"(--set k_max=...; the screen holds {preset.k_upper:g} {unit} whatever k_max is set)"]
    if getattr(task, "skill", "reposition") != "reorient":  # reorientation needs all four fingers
        hand = getattr(task, "hand", DEFAULT_HAND)  # the finger sets the task's hand has grasps of
        others = [f for f in finger_sets(getattr(task, "grasp_version", GRASP_VERSION), hand) if tuple(f) != fingers]
        tries += [f"another finger set (--set fingers={','.join(f)})" for f in others]
    friction = get_object(object_name).friction
    catalog = get_object("cube").friction
    tries.append(f"a higher friction in its file (now {friction:g}"
                 + (f"; the catalog's objects have {catalog:g})" if friction < catalog else ")"))
    return "; ".join(tries)


def task_grasps(object_name: str, task) -> GraspSet:
    """The grasps a task of config ``task`` starts ``object_name``'s envs from: those that pass the screen
    where ``task.grasp_screen``, else every cached one (generated on first use, as the screen is)."""
    if task.grasp_screen:
        return screened_grasps(object_name, task.fingers, task=task)
    return load_or_make_grasps(object_name, task.fingers, version=task.grasp_version, description=task.hand)


def cached_grasp_index(task) -> np.ndarray:
    """(N,) for each env of the built task ``task``, which of its object's cached grasps it starts from, by
    their order in the cache (:func:`load_or_make_grasps`), so that a screened pool's grasps keep their
    numbers."""
    cfg = task.config
    cached = {o: load_or_make_grasps(o, cfg.fingers, version=cfg.grasp_version, description=cfg.hand).qpos
              for o in set(task.env_object)}
    return np.array([int(np.argmin(np.abs(cached[o] - q).max(1))) for o, q in zip(task.env_object, task.grasp_qpos)])


def grasp_pool(config: TaskConfig) -> dict[str, GraspSet]:
    """The grasp pool of a task of config ``config``: each of ``config.object_names``, in order, mapped to
    the grasps its envs start from (:func:`task_grasps`). What a task's constructor takes as ``grasps``."""
    if not isinstance(config, TaskConfig):
        raise ValueError(f"config must be a TaskConfig, got {type(config).__name__}")
    return {name: task_grasps(name, config) for name in config.object_names}


def _refresh_packaged(version: int = GRASP_VERSION, hand: str = DEFAULT_HAND,
                      fingers_sets: tuple[tuple[str, ...], ...] | None = None) -> None:
    """Screen the packaged grasps of grasp ``version`` of every catalog object and every finger set of
    ``hand`` (or those of ``fingers_sets``), for each task revision of the finger set's preset
    (:func:`preset_revisions`), into the package (the screens of other versions stay)."""
    for fingers in fingers_sets or finger_sets(version, hand):
        for revision in preset_revisions(fingers, version):
            for name in resolve_objects("all"):
                res = load_or_run_screen(name, fingers, version=version, hand=hand, revision=revision)
                path = PACKAGED_DIR / screen_file(name, fingers, version=version, hand=hand, revision=revision)
                path.write_text(json.dumps(res, indent=1) + "\n")
                print(path.name, "drops per grasp", res["drops"], "kept", res["kept"], flush=True)


def preset_revisions(fingers: tuple[str, ...], version: int = GRASP_VERSION) -> tuple[int, ...]:
    """The task revisions the preset of these fingers has on grasp ``version``, each screened on its own:
    (1,) for the three fingers' skill 2 and for version 1, (1, 2) for skill 3 on version 2."""
    now = _preset(fingers, version).task_revision
    return tuple(range(1, now + 1))


def table(fingers_sets: tuple[tuple[str, ...], ...] | None = None, version: int = GRASP_VERSION,
          hand: str = DEFAULT_HAND) -> str:
    """The packaged screens of grasp ``version`` of ``hand`` as a markdown table: per object, finger set and
    task revision of its preset, the drops of each grasp and the grasps kept."""
    rows = ["| fingers | task revision | object | drops per grasp | kept | goals reached / ended |",
            "|---|---|---|---|---|---|"]
    for fingers in fingers_sets or finger_sets(version, hand):
        for revision in preset_revisions(fingers, version):
            for name in resolve_objects("all"):
                path = PACKAGED_DIR / screen_file(name, fingers, version=version, hand=hand, revision=revision)
                head = f"| {', '.join(fingers)} | {revision} | {name} |"
                if not path.exists():
                    rows.append(f"{head} (not screened) | | |")
                    continue
                r = json.loads(path.read_text())
                rows.append(f"{head} {', '.join(map(str, r['drops']))} | {len(r['kept'])} of {len(r['drops'])} | "
                            f"{sum(r['goals_reached']):,} / {sum(r['goals_ended']):,} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    import sys

    # refresh [VERSION [HAND [FINGERS]]]: screen every catalog object into the package (minutes); table: print them
    if sys.argv[1:2] in (["refresh"], ["table"]) and len(sys.argv) <= 5:
        v = int(sys.argv[2]) if len(sys.argv) >= 3 else GRASP_VERSION
        h = sys.argv[3] if len(sys.argv) >= 4 else DEFAULT_HAND
        only = (tuple(sys.argv[4].split(",")),) if len(sys.argv) == 5 else None
        if sys.argv[1] == "refresh":
            _refresh_packaged(v, h, only)
        else:
            print(table(only, version=v, hand=h), end="")
    else:
        raise SystemExit("usage: python -m tsigl.tasks.grasp_screen refresh|table [GRASP_VERSION [HAND [FINGERS]]]")
