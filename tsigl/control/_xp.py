"""numpy or torch behind numpy's names, so that the controller and the filter compute on either unchanged.

:func:`namespace` returns the ``numpy`` module itself for numpy inputs, so the numpy path is numpy's own
calls, bit for bit. Given a torch tensor it returns a :class:`TorchNamespace` on that tensor's device: the
same function names with numpy's signatures (``axis=``, ``keepdims=``), computed with torch ops in
float64 (as the numpy path computes), so a GPU batch never goes through the host. torch is imported only
when a tensor is passed in; the core install needs numpy alone. The controller, the filter's rows and the
exact QP solver (:mod:`tsigl.control.cbf_qp`) all compute through it.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def is_torch(x: Any) -> bool:
    """Whether ``x`` is a torch tensor (checked by type, without importing torch)."""
    return type(x).__module__.split(".")[0] == "torch"


def namespace(*xs: Any) -> Any:
    """``numpy``, or a :class:`TorchNamespace` on the device of the first torch tensor among ``xs``."""
    for x in xs:
        if is_torch(x):
            return TorchNamespace(x.device)
    return np


def is_numpy(xp: Any) -> bool:
    return xp is np


class _Linalg:
    def __init__(self, t: Any) -> None:
        self.t = t

    def pinv(self, x: Any) -> Any:
        return self.t.linalg.pinv(x)

    def norm(self, x: Any, axis: int | None = None, keepdims: bool = False) -> Any:
        return self.t.linalg.vector_norm(x, dim=axis, keepdim=keepdims)


class TorchNamespace:
    """The numpy functions the controller and the filter use, as torch ops on one device (float64)."""

    def __init__(self, device: Any) -> None:
        import torch

        self.t = torch
        self.device = device
        self.float64 = torch.float64
        self.linalg = _Linalg(torch)
        self.inf = float("inf")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, TorchNamespace) and other.device == self.device

    __hash__ = None  # type: ignore[assignment]

    # ---- construction ------------------------------------------------------------------------------
    def asarray(self, x: Any, dtype: Any = float) -> Any:
        """A float64 (``dtype=bool``: bool) tensor on this device; a tensor already so is returned as is."""
        dt = self.t.bool if dtype is bool else self.t.float64
        if self.t.is_tensor(x):
            return x.to(device=self.device, dtype=dt)
        arr = np.asarray(x, dtype=bool if dtype is bool else np.float64)
        if not arr.flags.writeable:  # a broadcast view of a config constant: torch wants memory it may own
            arr = arr.copy()
        return self.t.as_tensor(arr, device=self.device)

    def eye(self, n: int) -> Any:
        return self.t.eye(n, dtype=self.t.float64, device=self.device)

    def arange(self, n: int) -> Any:
        return self.t.arange(n, device=self.device)

    def zeros(self, shape: Any) -> Any:
        return self.t.zeros(tuple(shape), dtype=self.t.float64, device=self.device)

    def ones(self, shape: Any, dtype: Any = float) -> Any:
        dt = self.t.bool if dtype is bool else self.t.float64
        return self.t.ones(tuple(shape), dtype=dt, device=self.device)

    def zeros_like(self, x: Any) -> Any:
        return self.t.zeros_like(x)

    def copy(self, x: Any) -> Any:
        return x.clone()

    def ascontiguousarray(self, x: Any) -> Any:
        return x.contiguous()

    # ---- shape ---------------------------------------------------------------------------------------
    def stack(self, xs: Any, axis: int = 0) -> Any:
        return self.t.stack(list(xs), dim=axis)

    def concatenate(self, xs: Any, axis: int = 0) -> Any:
        return self.t.cat(list(xs), dim=axis)

    def broadcast_to(self, x: Any, shape: Any) -> Any:
        return self.t.broadcast_to(self.asarray(x) if not self.t.is_tensor(x) else x, tuple(shape))

    def swapaxes(self, x: Any, a: int, b: int) -> Any:
        return self.t.swapaxes(x, a, b)

    # ---- arithmetic ----------------------------------------------------------------------------------
    def einsum(self, subscripts: str, *ops: Any) -> Any:
        return self.t.einsum(subscripts, *ops)

    def matmul(self, a: Any, b: Any) -> Any:
        return self.t.matmul(a, b)

    def sqrt(self, x: Any) -> Any:
        return self.t.sqrt(x)

    def abs(self, x: Any) -> Any:
        return self.t.abs(x)

    def where(self, c: Any, x: Any, y: Any) -> Any:
        return self.t.where(c, x, y)

    def maximum(self, x: Any, y: Any) -> Any:
        return self.t.maximum(x, y) if self.t.is_tensor(y) else self.t.clamp(x, min=y)

    def minimum(self, x: Any, y: Any) -> Any:
        return self.t.minimum(x, y) if self.t.is_tensor(y) else self.t.clamp(x, max=y)

    def sum(self, x: Any, axis: Any = None, keepdims: bool = False) -> Any:
        return x.sum() if axis is None else x.sum(dim=axis, keepdim=keepdims)

    def amin(self, x: Any, axis: int) -> Any:
        return self.t.amin(x, dim=axis)

    def amax(self, x: Any, axis: int) -> Any:
        return self.t.amax(x, dim=axis)

    def cumsum(self, x: Any, axis: int) -> Any:
        return self.t.cumsum(x, dim=axis)

    # ---- sorting and selection -----------------------------------------------------------------------
    def argsort(self, x: Any, axis: int = -1) -> Any:
        return self.t.argsort(x, dim=axis)

    def take_along_axis(self, x: Any, idx: Any, axis: int) -> Any:
        """numpy's: ``idx`` is broadcast over ``x``'s other axes (torch.gather wants them expanded)."""
        xs, ids = list(x.shape), list(idx.shape)
        xs[axis] = ids[axis] = 1
        shape = list(self.t.broadcast_shapes(xs, ids))
        shape[axis] = idx.shape[axis]
        return self.t.gather(x, axis, idx.expand(*shape))

    def argmax(self, x: Any, axis: int) -> Any:
        """Index of the first True of a bool tensor along ``axis``, as numpy's argmax gives it (torch's
        does not promise the first of equal maxima)."""
        if x.dtype != self.t.bool:
            raise TypeError(f"argmax takes a bool tensor here, got {x.dtype}")
        n = x.shape[axis]
        ar = self.t.arange(n, 0, -1, device=x.device).reshape((n,) + (1,) * (x.ndim - 1 - axis % x.ndim))
        return self.t.argmax(x.to(self.t.int64) * ar, dim=axis)

    # ---- predicates ----------------------------------------------------------------------------------
    def isfinite(self, x: Any) -> Any:
        return self.t.isfinite(x)

    def all(self, x: Any) -> bool:
        return bool(self.t.all(x))

    def any(self, x: Any, axis: Any = None) -> Any:
        return bool(self.t.any(x)) if axis is None else self.t.any(x, dim=axis)

    def flatnonzero(self, x: Any) -> Any:
        return self.t.nonzero(x.reshape(-1)).reshape(-1)


__all__ = ["TorchNamespace", "is_numpy", "is_torch", "namespace"]
