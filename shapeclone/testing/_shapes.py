"""The kit's analytic shapes: spheres, ellipsoids, boxes and capsules, scaled and rotated."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

# (kind, size parameters, stretch along x, y, z, rotation angle about (1, 2, 3)) of each kit shape
_RECIPES = (
    ("sphere", (1.0,), (1.0, 1.0, 1.0), 0.0),
    ("ellipsoid", (1.0,), (1.6, 1.1, 0.7), 0.6),
    ("ellipsoid", (1.2,), (1.3, 1.0, 0.8), 1.9),
    ("ellipsoid", (0.8,), (2.0, 1.2, 0.9), 2.7),
    ("box", (1.8, 1.4, 1.0), (1.0, 1.0, 1.0), 0.4),
    ("box", (2.2, 1.2, 0.9), (1.0, 1.0, 1.0), 1.3),
    ("capsule", (1.6, 0.6), (1.0, 1.0, 1.0), 0.9),
    ("capsule", (1.0, 0.8), (1.0, 0.9, 1.1), 2.2),
)


def _mesh(kind: str, size: tuple[float, ...]):
    import trimesh

    if kind in ("sphere", "ellipsoid"):
        return trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    if kind == "box":
        return trimesh.creation.box(extents=size)
    return trimesh.creation.capsule(height=size[0], radius=size[1], count=(16, 16))


@lru_cache(maxsize=1)
def _meshes() -> tuple:
    from trimesh.transformations import rotation_matrix

    out = []
    for i, (kind, size, stretch, angle) in enumerate(_RECIPES):
        m = _mesh(kind, size)
        m.apply_transform(np.diag([*stretch, 1.0]))
        m.apply_transform(rotation_matrix(angle, [1.0, 2.0, 3.0]))
        m.apply_translation([0.5 * i, -0.25 * i, 0.1 * i])
        m.vertices.flags.writeable = False
        out.append((f"{kind}-{i}", m))
    return tuple(out)


def kit_shapes(n: int | None = None) -> list:
    """The kit's ``n`` (default all 8) closed analytic shapes as new :class:`Shape` objects, each with
    ``meta['id']`` (``sphere-0``, ``ellipsoid-1``, ...); lengths of order 1, no two alike."""
    from ..shape import Shape

    return [Shape(mesh=m.copy(), meta={"id": name}) for name, m in _meshes()[:n]]
