"""Numpy values as JSON types: what the API, the bridge protocol and the recordings send."""

from __future__ import annotations

import math

import numpy as np


def to_jsonable(obj):
    """Recursively convert numpy values to JSON types (non-finite floats -> None)."""
    if isinstance(obj, np.ndarray):
        if obj.dtype == bool:
            return obj.tolist()
        if np.issubdtype(obj.dtype, np.integer):
            return obj.tolist()
        if np.all(np.isfinite(obj)):
            return obj.tolist()
        return np.where(np.isfinite(obj), obj, None).tolist() if obj.ndim else None
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
