"""Snapshots of inputs and outputs, compared by value and bytes (to find mutations and differences)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np


class Node(dict):
    """An object's snapshot: field -> snapshot. ``open``: fields may be added later (cached properties)."""

    def __init__(self, kind: str, items: Mapping[str, Any], open: bool = False) -> None:
        super().__init__(items)
        self.kind, self.open = kind, open


def snapshot(obj: Any, depth: int = 0) -> Any:
    """A comparable copy of ``obj``: arrays by dtype, shape and bytes, floats by repr (nan == nan)."""
    if isinstance(obj, np.ndarray):
        return ("array", obj.dtype.str, obj.shape, obj.tobytes())
    if obj is None or isinstance(obj, (str, bytes, bool, int)):
        return obj
    if isinstance(obj, (float, np.floating)):
        return ("float", repr(float(obj)))
    if isinstance(obj, np.generic):
        return ("scalar", repr(obj))
    if isinstance(obj, Mapping):
        return Node("mapping", {str(k): snapshot(v, depth + 1) for k, v in obj.items()})
    if isinstance(obj, (list, tuple)):
        return Node(type(obj).__name__, {str(i): snapshot(v, depth + 1) for i, v in enumerate(obj)})
    return _object_snapshot(obj, depth)


def _object_snapshot(obj: Any, depth: int) -> Any:
    from pydantic import BaseModel

    from ..shape import Shape

    if isinstance(obj, BaseModel):
        return Node(type(obj).__name__, {"params": snapshot(obj.model_dump(), depth + 1)})
    if type(obj).__name__ == "Trimesh":  # a mesh is its vertices and faces (its cache is not data)
        return Node("Trimesh", {"vertices": snapshot(np.asarray(obj.vertices)), "faces": snapshot(np.asarray(obj.faces))})
    if isinstance(obj, Shape):  # cached properties may appear; what was there must not change
        return Node(type(obj).__name__, {k: snapshot(v, depth + 1) for k, v in vars(obj).items()}, open=True)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return Node(type(obj).__name__, {f.name: snapshot(getattr(obj, f.name), depth + 1) for f in dataclasses.fields(obj)})
    if hasattr(obj, "__dict__") and depth < 6 and not callable(obj):
        return Node(type(obj).__name__, {k: snapshot(v, depth + 1) for k, v in vars(obj).items()})
    return ("repr", type(obj).__name__, repr(obj))


def difference(before: Any, after: Any, path: str = "") -> str | None:
    """The first path where two snapshots differ (``None`` when they are equal)."""
    if isinstance(before, Node) and isinstance(after, Node) and before.kind == after.kind:
        for key, value in before.items():
            if key not in after:
                return f"{_join(path, key)} disappeared"
            found = difference(value, after[key], _join(path, key))
            if found:
                return found
        extra = [k for k in after if k not in before]
        if extra and not before.open:
            return f"{_join(path, extra[0])} appeared"
        return None
    if before != after:
        return f"{path or 'the value'} changed ({_short(before)} -> {_short(after)})"
    return None


def _join(path: str, key: str) -> str:
    return f"{path}[{key}]" if key.isdigit() else f"{path}.{key}" if path else key


def _short(snap: Any) -> str:
    if isinstance(snap, tuple) and snap and snap[0] == "array":
        return f"array {snap[1]} {snap[2]}"
    if isinstance(snap, tuple) and snap and snap[0] in ("float", "scalar"):
        return snap[1]
    if isinstance(snap, Node):
        return f"{snap.kind} with {len(snap)} fields"
    text = repr(snap)
    return text if len(text) < 60 else text[:57] + "..."
