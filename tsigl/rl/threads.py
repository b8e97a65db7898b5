"""Torch's thread count around a rollout: one thread while the simulator's threads own the cores.

Torch's intra-op threads spin while they wait for work; beside MuJoCo's threads stepping the envs, they
slow both. Training and evaluation therefore run the policy on one thread during rollouts, and training
gives the PPO update the cores while the simulator is idle (:func:`tsigl.rl.train.ppo_iteration`).
Nothing is set at import: the caller's setting is restored on exit.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the body with ``torch.set_num_threads(n)``, then restore the previous count."""
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"torch threads must be a positive integer, got {n!r}")
    prev = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(prev)
