"""Small-vector helpers for (N, 3) arrays: 3 × 3 products without BLAS (faster and thread-free
for millions of tiny products)."""

from __future__ import annotations

import numpy as np


def apply3(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """v (N, 3), M (3, 3) → (M · vᵀ)ᵀ (N, 3), i.e. ``v @ M.T``, in v's float precision.

    Works on contiguous coordinate rows (structure of arrays): several times faster than BLAS
    or broadcasting for millions of 3-vectors.
    """
    M = np.asarray(M, dtype=v.dtype if np.issubdtype(v.dtype, np.floating) else np.float64)
    x, y, z = np.ascontiguousarray(np.asarray(v).T)
    return np.stack([M[i, 0] * x + M[i, 1] * y + M[i, 2] * z for i in range(3)], axis=1)


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of (N, 3) arrays (b may be a (3,) vector) → (N,)."""
    b = np.broadcast_to(b, a.shape)
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]
