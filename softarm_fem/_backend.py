"""One implementation, two array backends: the kinematics run on numpy arrays and on torch tensors alike.

Only the handful of functions whose names differ between numpy and torch are wrapped here; everything else
(`sqrt`, `sin`, `where`, `stack`, `einsum`, `@`) has the same spelling in both.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
import torch

Array = Any  # np.ndarray | torch.Tensor


def namespace(x: Array) -> ModuleType:
    """`torch` for tensors, `numpy` for everything else."""
    return torch if isinstance(x, torch.Tensor) else np


def asarray_like(values: Any, like: Array) -> Array:
    """`values` as an array of the same backend, dtype and device as `like`."""
    if isinstance(like, torch.Tensor):
        return torch.as_tensor(np.asarray(values), dtype=like.dtype, device=like.device)
    return np.asarray(values, dtype=np.result_type(like.dtype, np.float64))


def atan2(y: Array, x: Array) -> Array:
    return torch.atan2(y, x) if isinstance(y, torch.Tensor) else np.arctan2(y, x)


def zeros_like(x: Array) -> Array:
    return torch.zeros_like(x) if isinstance(x, torch.Tensor) else np.zeros_like(x)


def eye_like(n: int, batch_shape: tuple[int, ...], like: Array) -> Array:
    """Identity matrices of shape (*batch_shape, n, n) on `like`'s backend."""
    if isinstance(like, torch.Tensor):
        return torch.eye(n, dtype=like.dtype, device=like.device).expand(*batch_shape, n, n).clone()
    return np.broadcast_to(np.eye(n, dtype=like.dtype), (*batch_shape, n, n)).copy()
