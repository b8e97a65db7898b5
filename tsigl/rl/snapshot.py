"""Snapshot and restore the whole changing state of a training env, so that a resumed run goes on with
the episodes it had, bit for bit, instead of restarting them all.

A restarted batch of episodes is not the run it continues: for ~150 iterations only short episodes end,
so the success EMA dips, and every env is in the same phase of its episode. Our runs at the paper's
budget span several sittings, so each would carry those dips.

:func:`env_state` walks the env's object graph (our own classes only) and copies what it finds:

- arrays, tensors, TensorDicts, numpy generators (their bit-generator state) and plain values (numbers,
  strings, containers and dataclasses of them); configs (frozen dataclasses without arrays) are compared,
  not written: a snapshot of an env built under another config is refused;
- an object with ``state_dict`` / ``check_state_dict`` / ``load_state_dict`` (:class:`BatchSim`: the
  MuJoCo state rows and the randomized model fields) through those;
- callables, mujoco objects and modules are skipped: they hold no episode state (the models' changing
  fields come through the simulator's ``state_dict``).

Any other type is a TypeError, so that new state is never dropped without a decision.
:func:`load_env_state` checks the whole snapshot against the env first and writes nothing if any part
does not fit (another task, or code that changed the env's state since): a ValueError names it. A class
may name, in ``SNAPSHOT_RETIRED``, attributes that snapshots of its earlier versions hold and that it
dropped as dead state; a restore skips those, so that the earlier checkpoints still resume. In
``SNAPSHOT_ADDED`` it names attributes newer than some snapshots, which a restore from those leaves as built.
"""

from __future__ import annotations

import copy
import dataclasses
import types
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

def _ours(v: Any) -> bool:
    return type(v).__module__.startswith("tsigl.")


def _has_state_dict(v: Any) -> bool:
    return all(callable(getattr(v, m, None)) for m in ("state_dict", "check_state_dict", "load_state_dict"))


def _plain(v: Any) -> bool:
    """Numbers, strings, arrays, and containers / dataclasses holding only those."""
    if v is None or isinstance(v, (bool, int, float, str, np.generic, np.ndarray)):
        return True
    if isinstance(v, (list, tuple)):
        return all(_plain(x) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, (str, int)) and _plain(x) for k, x in v.items())
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return all(_plain(getattr(v, f.name)) for f in dataclasses.fields(v))
    return False


#: config fields that change speed, not the env (as in :func:`tsigl.rl.train.task_settings_diff`)
SPEED_ONLY_FIELDS: tuple[str, ...] = ("threads",)


def _is_config(v: Any) -> bool:
    """A frozen dataclass holding no arrays: a configuration (TaskConfig, CBFConfig, ...), not state."""
    if not (dataclasses.is_dataclass(v) and not isinstance(v, type) and v.__dataclass_params__.frozen):
        return False
    for x in (getattr(v, f.name) for f in dataclasses.fields(v)):
        if isinstance(x, np.ndarray) or (dataclasses.is_dataclass(x) and not _is_config(x)):
            return False
    return True


def _speed_free(cfg: Any) -> Any:
    return dataclasses.replace(cfg, **{f: None for f in SPEED_ONLY_FIELDS if hasattr(cfg, f)})


def _kind(v: Any, seen: set[int], where: str) -> str | None:
    """How a value is snapshotted, or None where it is skipped."""
    if isinstance(v, np.ndarray):
        return "array"
    if isinstance(v, np.random.Generator):
        return "rng"
    if isinstance(v, torch.Tensor):
        return "tensor"
    if isinstance(v, TensorDict):
        return "tensordict"
    if _plain(v):
        return "value"
    if _ours(v):
        # an object reached before by another path (the controller's sim is the task's) is saved once
        return None if id(v) in seen else "object"
    if (isinstance(v, (types.FunctionType, types.MethodType, types.BuiltinFunctionType, types.ModuleType, type))
            or type(v).__module__.startswith("mujoco")):
        return None
    raise TypeError(f"cannot snapshot {where}: a {type(v).__module__}.{type(v).__name__} holds state of unknown kind")


def _snap_object(obj: Any, seen: set[int], where: str) -> dict[str, Any]:
    seen.add(id(obj))
    if _has_state_dict(obj):
        return {"__state_dict__": obj.state_dict()}
    out: dict[str, Any] = {}
    for name, v in vars(obj).items():
        at = f"{where}.{name}"
        kind = _kind(v, seen, at)
        if kind == "array":
            out[name] = (kind, v.copy())
        elif kind == "rng":
            out[name] = (kind, copy.deepcopy(v.bit_generator.state))
        elif kind == "tensor":
            out[name] = (kind, v.detach().clone())
        elif kind == "tensordict":
            out[name] = (kind, {k: t.detach().clone() for k, t in v.items()})
        elif kind == "value":
            out[name] = (kind, copy.deepcopy(v))
        elif kind == "object":
            out[name] = (kind, _snap_object(v, seen, at))
        else:  # recorded, so that a restore can tell a skipped attribute from one the code added since
            out[name] = ("skip", None)
    return out


def env_state(env: Any) -> dict[str, Any]:
    """A deep copy of everything that changes in ``env`` (an object of ours) as it steps."""
    if not _ours(env):
        raise TypeError(f"env_state needs an env of tsigl's, got {type(env).__name__}")
    return _snap_object(env, set(), type(env).__name__)


def _restore_object(obj: Any, snap: dict[str, Any], seen: set[int], where: str, write: bool) -> None:
    """Walk ``obj`` as :func:`_snap_object` did; check ``snap`` against it, and with ``write`` restore it."""
    seen.add(id(obj))
    if _has_state_dict(obj):
        if set(snap) != {"__state_dict__"}:
            raise ValueError(f"{where}: the snapshot holds its attributes, this code keeps a state_dict")
        (obj.load_state_dict if write else obj.check_state_dict)(snap["__state_dict__"])
        return
    if "__state_dict__" in snap:
        raise ValueError(f"{where}: the snapshot holds a state_dict, this code keeps attributes")
    for name, cur in list(vars(obj).items()):
        at = f"{where}.{name}"
        if name not in snap:
            if name in getattr(type(obj), "SNAPSHOT_ADDED", frozenset()):
                continue  # newer than the snapshot: kept as built, which is what the class documents for it
            raise ValueError(f"{at} is not in the snapshot (the env's code changed since it was saved)")
        kind, val = snap[name]
        if kind == "skip":  # a callable, a mujoco object, or an object saved by another path
            continue
        if kind == "array":
            if isinstance(cur, np.ndarray) and (cur.shape != val.shape or cur.dtype != val.dtype):
                raise ValueError(f"{at}: the snapshot's array is {val.dtype}{val.shape}, this env's {cur.dtype}{cur.shape}")
            if write:
                if isinstance(cur, np.ndarray) and cur.flags.writeable:
                    cur[...] = val  # in place: other objects may hold this array
                else:
                    setattr(obj, name, val.copy())
        elif kind == "rng":
            if not isinstance(cur, np.random.Generator):
                raise ValueError(f"{at}: the snapshot holds a random generator, this env a {type(cur).__name__}")
            if write:
                cur.bit_generator.state = copy.deepcopy(val)
        elif kind == "tensor":
            if not (isinstance(cur, torch.Tensor) and cur.shape == val.shape and cur.dtype == val.dtype):
                raise ValueError(f"{at}: the snapshot's tensor {val.dtype}{tuple(val.shape)} does not fit this env's")
            if write:
                cur.copy_(val)
        elif kind == "tensordict":
            if not (isinstance(cur, TensorDict) and set(cur.keys()) == set(val)
                    and all(cur[k].shape == t.shape for k, t in val.items())):
                raise ValueError(f"{at}: the snapshot's TensorDict does not fit this env's")
            if write:
                for k, t in val.items():
                    cur[k].copy_(t)
        elif kind == "value":
            if _is_config(val):  # the env's identity, not its state: it must match, and stays as built
                if not (_is_config(cur) and _speed_free(cur) == _speed_free(val)):
                    raise ValueError(f"{at}: the snapshot's {type(val).__name__} differs from this env's")
            elif write:
                setattr(obj, name, copy.deepcopy(val))
        elif kind == "object":
            if not _ours(cur):
                raise ValueError(f"{at}: the snapshot holds an object, this env a {type(cur).__name__}")
            if id(cur) not in seen:
                _restore_object(cur, val, seen, at, write)
        else:
            raise ValueError(f"{at}: unknown snapshot entry {kind!r}")
    # state an earlier version of the class kept and this one dropped on purpose (nothing read it)
    retired = getattr(type(obj), "SNAPSHOT_RETIRED", frozenset())
    extra = sorted(set(snap) - set(vars(obj)) - set(retired))
    if extra:
        raise ValueError(f"{where}: the snapshot holds {', '.join(extra)}, which this env does not")


def load_env_state(env: Any, state: dict[str, Any]) -> None:
    """Put ``env`` back in the state :func:`env_state` saved. Checks all of it first: on a ValueError
    (naming the first part that does not fit) the env is unchanged."""
    if not isinstance(state, dict):
        raise ValueError(f"an env state is a dict, got {type(state).__name__}")
    name = type(env).__name__
    _restore_object(env, state, set(), name, write=False)
    _restore_object(env, state, set(), name, write=True)
