"""Observation/action noise and latency, per environment.

A :class:`DelayLine` holds the last ``max_latency + 1`` values of a batched signal; reading it returns,
for each environment, the value pushed ``latency[n]`` steps ago, plus Gaussian noise. Tasks keep one for
observations and one for actions (paper §4.1.1: "random noise and latency for RL observations and
actions ... model backlash, signal transmission errors").
"""

from __future__ import annotations

import numpy as np


class DelayLine:
    """Per-env delayed, noisy copy of a ``(N, D)`` signal."""

    def __init__(self, n_envs: int, dim: int, max_latency: int = 0, noise_std: float = 0.0,
                 rng: np.random.Generator | None = None):
        if n_envs < 1 or dim < 1:
            raise ValueError(f"DelayLine needs n_envs >= 1 and dim >= 1, got {n_envs}, {dim}")
        if max_latency < 0:
            raise ValueError(f"max_latency must be >= 0, got {max_latency}")
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        self.n_envs, self.dim, self.max_latency, self.noise_std = n_envs, dim, max_latency, noise_std
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.buffer = np.zeros((max_latency + 1, n_envs, dim))
        self.head = 0
        self.latency = np.zeros(n_envs, dtype=int)

    def set_latency(self, latency: np.ndarray | int) -> None:
        """Latency in steps per env, each in ``[0, max_latency]``."""
        lat = np.broadcast_to(np.asarray(latency, dtype=int), (self.n_envs,)).copy()
        if (lat < 0).any() or (lat > self.max_latency).any():
            raise ValueError(f"latency must lie in [0, {self.max_latency}], got {lat.min()}..{lat.max()}")
        self.latency = lat

    def reset(self, idx: np.ndarray, value: np.ndarray) -> None:
        """Fill the whole history of envs ``idx`` with ``value`` (len(idx), D): no stale data after a reset."""
        self.buffer[:, idx] = value

    def push(self, value: np.ndarray) -> np.ndarray:
        """Store this step's ``(N, D)`` value and return what each env sees now (delayed + noise)."""
        value = np.asarray(value, dtype=float)
        if value.shape != (self.n_envs, self.dim):
            raise ValueError(f"DelayLine.push expects shape {(self.n_envs, self.dim)}, got {value.shape}")
        if not np.isfinite(value).all():
            raise ValueError("DelayLine.push got NaN or inf values")
        self.head = (self.head + 1) % (self.max_latency + 1)
        self.buffer[self.head] = value
        slot = (self.head - self.latency) % (self.max_latency + 1)
        out = self.buffer[slot, np.arange(self.n_envs)]
        if self.noise_std > 0:
            out = out + self.rng.normal(0.0, self.noise_std, out.shape)
        return out
