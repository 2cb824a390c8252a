"""`Shape`: one closed 3-D object, as a triangle mesh and/or a signed-distance level set."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from .errors import InputError, ShapeError
from .geometry.inertia import MeshIntegrals, PrincipalFrame, frame_extents, mesh_integrals, principal_frame
from .geometry.levelset import LevelSet, levelset_to_mesh, mesh_to_levelset

trimesh = module("trimesh")

MESH_SUFFIXES = (".stl", ".ply", ".obj")


class Shape:
    """One closed 3-D object, immutable.

    Built from a mesh (``Shape(mesh=...)``), a level set (``Shape(levelset=...)``) or both. The
    missing representation is derived on first use: SDF -> mesh by marching cubes, mesh -> SDF by
    exact signed distance on a ``levelset_resolution``³ grid. Derived quantities are cached
    properties computed from the mesh (trimesh's exact mass properties of the closed surface).

    A Shape never changes: its mesh arrays, level-set values and derived arrays are read-only
    (the Shape takes the mesh it is given and freezes its arrays; trimesh's in-place operations
    such as ``apply_transform`` belong on a ``mesh.copy()``), ``meta`` (provenance: source
    file, label, seed, targets, ...) is a read-only mapping, and no attribute can be set.
    Operations return new shapes: :meth:`with_meta`, :meth:`with_levelset`, :meth:`on_grid`,
    :meth:`transformed` and the transforms built on it.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh | None = None,
        levelset: LevelSet | None = None,
        meta: Mapping[str, Any] | None = None,
        levelset_resolution: int = 45,
        levelset_padding: int = 2,
        validate: bool = True,
    ) -> None:
        if mesh is None and levelset is None:
            raise ShapeError("a Shape needs a mesh or a level set")
        state = self.__dict__
        if mesh is not None:
            if not isinstance(mesh, trimesh.Trimesh):
                raise ShapeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
            if validate:
                check_mesh(mesh)
            state["mesh"] = freeze_mesh(mesh)
        if levelset is not None:
            state["levelset"] = levelset
        state["meta"] = frozen_meta(meta or {})
        state["levelset_resolution"] = int(levelset_resolution)
        state["levelset_padding"] = int(levelset_padding)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(
            f"a Shape is immutable: cannot set {name!r}; use with_meta(...), with_levelset(...), on_grid(...) "
            f"or a transform, which return a new Shape"
        )

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"a Shape is immutable: cannot delete {name!r}")

    def __getstate__(self) -> dict[str, Any]:
        # a mappingproxy does not pickle (Dask ships shapes between processes)
        return {**self.__dict__, "meta": thawed(self.meta)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # unpickled arrays are writeable again: freeze them as the constructor does
        self.__dict__.update({k: frozen_value(v) for k, v in state.items()})
        self.__dict__["meta"] = frozen_meta(state.get("meta", {}))
        if "mesh" in state:
            freeze_mesh(state["mesh"])

    def _derive(self, drop: Iterable[str] = (), **attributes: Any) -> Shape:
        """A new shape of this class sharing this one's state and caches, less ``drop``, with ``attributes``."""
        new, drop = object.__new__(type(self)), set(drop)
        new.__dict__.update({k: v for k, v in self.__dict__.items() if k not in drop})
        new.__dict__.update(attributes)
        return new

    def with_meta(self, **fields: Any) -> Shape:
        """A new shape with ``fields`` merged into ``meta``, sharing the mesh, the level set and
        every cached derived quantity."""
        return self._derive(meta=frozen_meta({**self.meta, **fields}))

    # -- constructors -------------------------------------------------------------------
    @classmethod
    def from_mesh(cls, vertices: np.ndarray, faces: np.ndarray, **kw: Any) -> Shape:
        return cls(mesh=trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=True), **kw)

    @classmethod
    def from_levelset(cls, values: np.ndarray, origin=(0.0, 0.0, 0.0), spacing: float = 1.0, **kw: Any) -> Shape:
        return cls(levelset=LevelSet(values, np.asarray(origin, float), spacing), **kw)

    @classmethod
    def load(cls, path: str | Path, repair: bool = False, **kw: Any) -> Shape:
        """Load an STL/PLY/OBJ mesh. Invalid meshes raise ShapeError naming the file unless
        ``repair=True`` (manifold3d), which is recorded in ``meta['repaired']``."""
        path = Path(path)
        if path.suffix.lower() not in MESH_SUFFIXES:
            raise InputError(f"{path}: unsupported mesh format {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
        if not path.exists():
            raise InputError(f"{path}: no such file")
        try:
            mesh = trimesh.load(path, force="mesh", process=True)
        except Exception as exc:  # trimesh raises many types for broken files
            raise InputError(f"{path}: cannot read mesh ({exc})") from exc
        meta = {"source": str(path)}
        try:
            check_mesh(mesh)
        except ShapeError as exc:
            if not repair:
                raise ShapeError(f"{path}: {exc} (load with repair=True to repair it with manifold3d)") from None
            mesh = repair_mesh(mesh)
            check_mesh(mesh)
            meta["repaired"] = str(exc)
        return cls(mesh=mesh, meta=meta, validate=False, **kw)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        if path.suffix.lower() not in MESH_SUFFIXES:
            raise InputError(f"{path}: unsupported mesh format {path.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.mesh.export(path)
        return path

    # -- representations ----------------------------------------------------------------
    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        return freeze_mesh(levelset_to_mesh(self.__dict__["levelset"]))

    @cached_property
    def levelset(self) -> LevelSet:
        return mesh_to_levelset(self.mesh, self.levelset_resolution, self.levelset_padding)

    @property
    def has_mesh(self) -> bool:
        return "mesh" in self.__dict__

    @property
    def has_levelset(self) -> bool:
        return "levelset" in self.__dict__

    # -- derived quantities -------------------------------------------------------------
    @cached_property
    def _mass(self) -> MeshIntegrals:
        # one pass over the faces gives volume, area, centroid and inertia (unit density: mass ==
        # volume), 4x faster than trimesh's mass_properties (geometry/inertia.py)
        m = self.mesh
        return frozen_value(mesh_integrals(m.vertices, m.faces))

    @property
    def volume(self) -> float:
        return self._mass.volume

    @property
    def area(self) -> float:
        return self._mass.area

    @property
    def centroid(self) -> np.ndarray:
        return self._mass.centroid

    @property
    def inertia(self) -> np.ndarray:
        """Inertia tensor about the centroid, unit density (mass = volume)."""
        return self._mass.inertia

    @cached_property
    def principal_frame(self) -> PrincipalFrame:
        return frozen_value(principal_frame(self.inertia, self.centroid))

    @cached_property
    def principal_extents(self) -> np.ndarray:
        """Extent (max - min) of the mesh vertices along each principal axis, in the frame's axis
        order (longest inertia axis first); within a degenerate eigenspace those of a
        rotation-invariant box (:func:`shapeclone.geometry.inertia.frame_extents`)."""
        return frozen_value(frame_extents(self.mesh.vertices, self.principal_frame))

    @cached_property
    def hull_volume(self) -> float:
        # manifold3d's quickhull, checked, else scipy's qhull (geometry/hull.py): the volume of scipy's hull to < 1e-7
        # relative on the snow grains at 45³ (tested); trimesh's convex_hull would also build a hull mesh
        from .geometry.hull import hull_volume

        return hull_volume(self.mesh.vertices)

    @property
    def bounds(self) -> np.ndarray:
        return frozen_value(np.asarray(self.mesh.bounds))

    # -- transforms ---------------------------------------------------------------------
    def transformed(self, matrix: np.ndarray) -> Shape:
        """Apply a 4x4 homogeneous transform (rigid or affine) to the mesh."""
        m = self.mesh.copy()
        m.apply_transform(np.asarray(matrix, float))
        return Shape(
            mesh=m,
            meta=dict(self.meta),
            levelset_resolution=self.levelset_resolution,
            levelset_padding=self.levelset_padding,
            validate=False,
        )

    def translated(self, offset) -> Shape:
        T = np.eye(4)
        T[:3, 3] = offset
        return self.transformed(T)

    def rotated(self, rotation: np.ndarray, about=None) -> Shape:
        about = self.centroid if about is None else np.asarray(about, float)
        T = np.eye(4)
        T[:3, :3] = rotation
        T[:3, 3] = about - rotation @ about
        return self.transformed(T)

    def scaled(self, factor: float | np.ndarray) -> Shape:
        T = np.eye(4)
        T[:3, :3] = np.diag(np.broadcast_to(np.asarray(factor, float), (3,)))
        return self.transformed(T)

    def in_principal_frame(self) -> Shape:
        """This shape moved so its centroid is the origin and its principal axes are x, y, z
        (x the longest dimension, z the shortest)."""
        f = self.principal_frame
        T = np.eye(4)
        T[:3, :3] = f.axes
        T[:3, 3] = -f.axes @ f.centroid
        return self.transformed(T)

    def with_levelset(
        self, resolution: int | None = None, padding: int | None = None, spacing: float | None = None, method: str = "exact"
    ) -> Shape:
        """A new shape whose level set is recomputed from the mesh at the given resolution
        (``method``: "exact" or "banded", see :func:`mesh_to_levelset`), sharing the mesh and its
        derived quantities."""
        res = resolution or self.levelset_resolution
        pad = self.levelset_padding if padding is None else padding
        ls = mesh_to_levelset(self.mesh, res, pad, spacing=spacing, method=method)
        return self._derive(levelset=ls, levelset_resolution=int(res), levelset_padding=int(pad))

    def on_grid(self, resolution: int, padding: int) -> Shape:
        """This shape with its level set derived on first use at ``resolution``³ with ``padding``
        cells, by this class's rule (a subclass may use a faster kernel), sharing the mesh and its
        derived quantities; ``self`` when that is the grid it already has or will derive."""
        resolution, padding = int(resolution), int(padding)
        same = resolution == self.levelset_resolution and padding == self.levelset_padding
        if same and (not self.has_levelset or self.levelset.shape == (resolution,) * 3):
            return self
        self.mesh  # noqa: B018 - the mesh the new level set derives from (it may derive from the old one)
        return self._derive(drop=("levelset",), levelset_resolution=resolution, levelset_padding=padding)

    def __repr__(self) -> str:
        parts = []
        if self.has_mesh:
            parts.append(f"mesh={len(self.mesh.faces)} faces")
        if self.has_levelset:
            parts.append(f"levelset={self.levelset.shape}")
        return f"Shape({', '.join(parts)})"


def freeze_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` with its vertex and face arrays made read-only (trimesh's cache stays valid, as
    the data it is keyed on can no longer change)."""
    for name in ("vertices", "faces"):
        arr = mesh._data.get(name)
        if arr is not None:
            arr.flags.writeable = False
    return mesh


class FrozenDict(dict):
    """A dict that refuses changes (a nested value of ``Shape.meta``; JSON-serialisable)."""

    def _refuse(self, *args: Any, **kw: Any) -> None:
        raise TypeError("Shape.meta is read-only: use shape.with_meta(...) for a shape with other metadata")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse

    def __reduce__(self):
        return (FrozenDict, (dict(self),))


class FrozenList(list):
    """A list that refuses changes (a nested value of ``Shape.meta``; equal to the same list)."""

    def _refuse(self, *args: Any, **kw: Any) -> None:
        raise TypeError("Shape.meta is read-only: use shape.with_meta(...) for a shape with other metadata")

    __setitem__ = __delitem__ = append = extend = insert = pop = remove = clear = sort = reverse = __iadd__ = __imul__ = _refuse

    def __reduce__(self):
        return (FrozenList, (list(self),))


def frozen_value(value: Any) -> Any:
    """``value`` made read-only: arrays as read-only views, dicts and lists as frozen copies
    (recursively), frozen dataclasses of arrays with their arrays read-only; others as they are."""
    if isinstance(value, np.ndarray):
        if not value.flags.writeable:
            return value
        view = value.view()
        view.flags.writeable = False
        return view
    if isinstance(value, (dict, MappingProxyType)):
        return FrozenDict({k: frozen_value(v) for k, v in value.items()})
    if isinstance(value, list):
        return FrozenList(frozen_value(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type) and value.__dataclass_params__.frozen:
        for f in dataclasses.fields(value):
            object.__setattr__(value, f.name, frozen_value(getattr(value, f.name)))
    return value


def frozen_meta(meta: Mapping[str, Any]) -> Mapping[str, Any]:
    """A read-only mapping over a private, deeply frozen copy of ``meta``."""
    return MappingProxyType({k: frozen_value(v) for k, v in meta.items()})


def thawed(value: Any) -> Any:
    """A plain, mutable deep copy of frozen metadata (dicts and lists; arrays copied)."""
    if isinstance(value, (dict, MappingProxyType)):
        return {k: thawed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [thawed(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.copy()
    return value


def check_mesh(mesh: trimesh.Trimesh) -> None:
    """Raise ShapeError unless the mesh is a closed, consistently wound, positive-volume surface
    without self-intersections (checked with manifold3d)."""
    if len(mesh.faces) < 4:
        raise ShapeError(f"mesh has {len(mesh.faces)} faces; a closed surface needs at least 4")
    if not mesh.is_watertight:
        raise ShapeError("mesh is not watertight (it has open edges or non-manifold edges)")
    if not mesh.is_winding_consistent:
        raise ShapeError("mesh winding is inconsistent (some faces point inwards)")
    vol = float(mesh.volume)
    if not np.isfinite(vol) or abs(vol) < 1e-12 * max(float(np.ptp(mesh.vertices)), 1e-300) ** 3:
        raise ShapeError(f"mesh has zero volume ({vol:g})")
    if vol < 0:
        raise ShapeError("mesh is inside-out (negative volume): its faces point inwards")
    if _self_intersects(mesh):
        raise ShapeError("mesh intersects itself")


def _to_manifold(mesh: trimesh.Trimesh):
    import manifold3d as m3d

    mm = m3d.Mesh(vert_properties=np.asarray(mesh.vertices, np.float32), tri_verts=np.asarray(mesh.faces, np.uint32))
    return m3d.Manifold(mm)


def _self_intersects(mesh: trimesh.Trimesh) -> bool:
    """True when manifold3d refuses the surface, or when two of its connected parts overlap
    (their boolean intersection has volume). A surface folded through itself within a single part
    is not detected by this check."""
    import manifold3d as m3d

    solid = _to_manifold(mesh)
    if solid.status() != m3d.Error.NoError:
        return True
    parts = solid.decompose()
    if len(parts) < 2:
        return False
    tol = 1e-9 * max(abs(float(mesh.volume)), 1e-300)
    for i in range(len(parts)):
        for j in range(i + 1, len(parts)):
            if (parts[i] ^ parts[j]).volume() > tol:
                return True
    return False


def repair_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Explicit repair: fill holes and fix winding (trimesh), then let manifold3d rebuild a
    valid solid (resolving self-intersections by union)."""
    import manifold3d as m3d

    m = mesh.copy()
    m.merge_vertices()
    m.update_faces(m.nondegenerate_faces())
    m.remove_unreferenced_vertices()
    trimesh.repair.fix_winding(m)
    trimesh.repair.fill_holes(m)
    trimesh.repair.fix_inversion(m)
    solid = _to_manifold(m)
    if solid.status() != m3d.Error.NoError:
        raise ShapeError(f"mesh could not be repaired by manifold3d ({solid.status()})")
    # overlapping parts are merged by a boolean union; the largest resulting solid is kept
    solid = m3d.Manifold.batch_boolean(solid.decompose(), m3d.OpType.Add)
    solid = max(solid.decompose(), key=lambda p: p.volume())
    out = solid.to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=True)
