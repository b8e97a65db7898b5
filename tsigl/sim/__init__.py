"""Batched MuJoCo simulation: N hands stepped in parallel threads, with per-env randomized physics."""

from tsigl.sim.batch import BatchSim, HandReadout, RandomizationConfig, SimConfig
from tsigl.sim.noise import DelayLine

__all__ = ["BatchSim", "DelayLine", "HandReadout", "RandomizationConfig", "SimConfig"]
