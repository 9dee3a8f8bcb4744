"""Tiny array-namespace shim so geometry functions accept numpy arrays or torch tensors.

Torch is never imported here: a tensor is recognised by its type's module name.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np


def is_torch(x) -> bool:
    return type(x).__module__.startswith("torch")


def _torch_ns():
    import torch

    return SimpleNamespace(
        name="torch",
        sin=torch.sin, cos=torch.cos, tan=torch.tan, atan2=torch.atan2, asin=torch.asin,
        acos=torch.acos, sqrt=torch.sqrt, clip=torch.clamp, where=torch.where,
        abs=torch.abs, sum=lambda x, axis, keepdims=False: torch.sum(x, dim=axis, keepdim=keepdims),
        stack=lambda xs, axis: torch.stack(xs, dim=axis),
        unbind=lambda x, axis: torch.unbind(x, dim=axis),
        matmul=torch.matmul, swap_last=lambda x: x.transpose(-1, -2),
    )


def _np_unbind(x: np.ndarray, axis: int) -> tuple:
    """The slices of x along ``axis`` (views); the last axis by plain indexing (4 against 16 µs
    for ``np.moveaxis``, on the few-hundred-point arrays of the tracker)."""
    if axis == -1:
        return tuple(x[..., i] for i in range(x.shape[-1]))
    return tuple(np.moveaxis(x, axis, 0))


_NP = SimpleNamespace(
    name="numpy",
    sin=np.sin, cos=np.cos, tan=np.tan, atan2=np.arctan2, asin=np.arcsin, acos=np.arccos,
    sqrt=np.sqrt, clip=np.clip, where=np.where, abs=np.abs,
    sum=lambda x, axis, keepdims=False: np.sum(x, axis=axis, keepdims=keepdims),
    stack=lambda xs, axis: np.stack(xs, axis=axis),
    unbind=_np_unbind,
    matmul=np.matmul, swap_last=lambda x: np.swapaxes(x, -1, -2),
)


def ns(*arrays):
    """Return the array namespace (numpy or torch) of the first array-like argument."""
    for a in arrays:
        if is_torch(a):
            return _torch_ns()
    return _NP


def as_float(x):
    """numpy input → float array (float64 unless already floating); torch tensors pass through."""
    if is_torch(x):
        return x if x.is_floating_point() else x.float()
    x = np.asarray(x)
    return x if x.dtype.kind == "f" else x.astype(np.float64)   # kind "f": numpy's floating types


PI = math.pi
