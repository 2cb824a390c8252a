"""An embryo for any closed shape: a statistical shape model of the parents' aligned, truncated
signed-distance fields.

Each parent's level set is sampled on one canonical grid in its principal frame, each axis scaled
by the parent's half-extent along it (so a unit box holds every parent) and the distance divided by
the mean half-extent, then truncated to ±``truncation``: the field near the surface, where the
shape is, carries the variance. The principal axes' signs are fixed by the third moment of the
solid along each (the heavier side positive), so mirrored parents do not blur into each other.
PCA of those fields keeps the modes that hold ``variance`` of the total. A clone draws one parent
by kernel weights on its conditioning targets (roundness, convexity, star-shapedness: the clone is
conditioned on its targets, not searched for), perturbs that parent's mode coefficients by
``jitter`` times the weighted spread of the coefficients, rebuilds the field, meshes its zero level
and scales it to the target principal lengths. Nothing assumes a star shape: concave, hollow,
handled parents keep their topology in the field, and relief down to one canonical grid step
(``2.5 / grid`` half-extents) survives.

Limits: the zero level of a blend of fields is not the blend of the shapes, so a clone far from
every parent (large ``jitter``) can pinch or merge parts; the largest connected part is kept.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property, partial

import numpy as np
from pydantic import Field

from shapeclone._lazy import module
from shapeclone.errors import InputError, ShapeError
from shapeclone.geometry.inertia import batch_volume_area
from shapeclone.geometry.levelset import LevelSet, mesh_to_levelset
from shapeclone.interfaces import Embryo, Params
from shapeclone.shape import Shape

from ..geometry.ellipsoid import SIZED_COLUMNS, shape_fractions

ndimage = module("scipy.ndimage")
measure = module("skimage.measure")
trimesh = module("trimesh")

SPAN = 1.25  # the canonical grid spans ±SPAN half-extents: room for the surface and a margin


def third_moment_signs(points: np.ndarray) -> np.ndarray:
    """+1/-1 per column of ``points`` (centred, in the principal frame): the sign that makes each
    axis' third moment positive; the third axis follows from the first two (a right-handed frame)."""
    m3 = np.mean(points**3, axis=0)
    s = np.where(m3 < 0, -1.0, 1.0)
    s[2] = s[0] * s[1]  # keep det = +1
    return s


def canonical_grid(grid: int) -> np.ndarray:
    """(grid³, 3) points of the canonical box [-SPAN, SPAN]³, C order."""
    u = np.linspace(-SPAN, SPAN, grid)
    return np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-1, 3)


def aligned_field(shape: Shape, grid: int, truncation: float) -> np.ndarray:
    """The shape's signed distance on the canonical grid (its principal frame, axes scaled by its
    half-extents, distance by their mean), truncated to ±truncation; flat (grid³,)."""
    ls, frame = shape.levelset, shape.principal_frame
    inside = ls.grid_points()[ls.values.ravel() < 0]
    if len(inside) < 4:
        raise ShapeError("a parent with fewer than 4 grid points inside cannot be aligned")
    signs = third_moment_signs(frame.to_local(inside))
    axes = frame.axes * signs[:, None]
    half = 0.5 * np.asarray(shape.principal_extents, float)
    world = (canonical_grid(grid) * half) @ axes + frame.centroid
    index = (world - ls.origin) / ls.spacing
    # beyond the parent's grid the point is outside: the largest positive value there
    phi = ndimage.map_coordinates(ls.values, index.T, order=1, mode="constant", cval=float(ls.values.max()))
    return np.clip(phi / half.mean(), -truncation, truncation)


def closed_zero_level(values: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices from the first node, faces) of a grid field's zero level, every part; the grid's
    border is set outside, so the surface is closed."""
    values = np.array(values, np.float64)
    values[[0, -1], :, :] = values[:, [0, -1], :] = values[:, :, [0, -1]] = np.abs(values).max() + spacing
    if values.min() >= 0:
        raise ShapeError("the field has no inside (no negative value)")
    verts, faces, _, _ = measure.marching_cubes(values, 0.0, spacing=(spacing,) * 3)
    return verts, faces


def largest_closed_part(mesh: trimesh.Trimesh, what: str = "the drawn field's zero level") -> trimesh.Trimesh:
    parts = mesh.split(only_watertight=True)
    if len(parts) == 0:
        raise ShapeError(f"{what} is not a closed surface")
    return max(parts, key=lambda m: abs(m.volume))


def zero_level(field: np.ndarray, grid: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of a canonical field's zero level in canonical units; every part."""
    verts, faces = closed_zero_level(field.reshape(grid, grid, grid), 2 * SPAN / (grid - 1))
    return verts - SPAN, faces


def volume_and_area(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, float]:
    """|volume| and area of a closed triangle mesh, without building one."""
    volumes, areas = batch_volume_area(vertices[None], faces)
    return abs(float(volumes[0])), float(areas[0])


def field_mesh(field: np.ndarray, grid: int, half_lengths: np.ndarray) -> trimesh.Trimesh:
    """The zero level of a canonical field, in the clone's frame (x along a), scaled so that its
    canonical unit box maps to ``half_lengths``; the largest connected part."""
    verts, faces = zero_level(field, grid)
    return largest_closed_part(trimesh.Trimesh(verts * half_lengths, faces, process=True))


class BandedShape(Shape):
    """A clone whose level set uses the banded kernel, as the parents' do (``Population.on_grid``),
    so that grid-dependent descriptors (roundness) measure both alike.

    ``siblings``, when set by the embryo (:meth:`with_siblings`), holds zero-argument callables
    that grow the other candidates drawn for the same targets, best first; a polisher may pick
    among them (they are built only when called)."""

    siblings: tuple = ()

    @cached_property
    def levelset(self) -> LevelSet:
        return mesh_to_levelset(self.mesh, self.levelset_resolution, self.levelset_padding, method="banded")

    def with_siblings(self, siblings) -> BandedShape:
        """This clone with sibling makers (see the class docstring), sharing everything else."""
        return self._derive(siblings=tuple(siblings))

    def __getstate__(self) -> dict:
        # the makers hold the fitted embryo: a shipped or stored clone leaves them behind
        return {k: v for k, v in super().__getstate__().items() if k != "siblings"}


class SDFModesEmbryo(Embryo):
    """A clone from a statistical shape model of the parents' signed-distance fields (module
    docstring); holds any closed shape."""

    class Params(Params):
        grid: int = Field(32, ge=12, le=96, description="canonical grid points per axis (relief down to 2.5/grid half-extents)")
        truncation: float = Field(0.25, gt=0.0, le=2.0, description="|distance| kept, in mean half-extents")
        variance: float = Field(0.98, gt=0.0, le=1.0, description="fraction of the fields' variance the modes keep")
        conditioning: tuple[str, ...] = Field(
            ("roundness", "convexity", "star_shapedness", "volume_surface_ratio", "equivalent_diameter"),
            description="target columns the parent draw is weighted on; V/A and the equivalent diameter as "
            "fractions of the target-length ellipsoid's",
        )
        bandwidth: float = Field(
            0.5, gt=0.0, description="kernel width on the conditioning targets, in parent standard deviations"
        )
        jitter: float = Field(
            0.5, ge=0.0, description="perturbation of the drawn parent's coefficients, in weighted standard deviations"
        )
        candidates: int = Field(
            16,
            ge=1,
            le=256,
            description="fields drawn per clone; the one whose V/A and diameter at the target lengths are nearest is grown",
        )

    def fit(self, parents) -> SDFModesEmbryo:
        p = self.params
        shapes = list(parents.shapes)
        if len(shapes) < 3:
            raise InputError(f"the sdf_modes embryo needs at least 3 parents, got {len(shapes)}")
        fields = np.stack([aligned_field(s, p.grid, p.truncation) for s in shapes])
        self.mean_ = fields.mean(axis=0)
        _, sv, vt = np.linalg.svd(fields - self.mean_, full_matrices=False)
        share = np.cumsum(sv**2) / max(float(np.sum(sv**2)), 1e-300)
        k = int(np.searchsorted(share, p.variance) + 1)
        self.modes_ = vt[:k]
        self.coefficients_ = (fields - self.mean_) @ self.modes_.T
        dna = parents.dna
        if all(c in dna.columns for c in ("a", "b", "c")):
            lengths = np.column_stack([np.asarray(dna[c], float) for c in ("a", "b", "c")])
        else:
            lengths = np.array([s.principal_extents for s in shapes], float)
        cols = [c for c in p.conditioning if c in dna.columns]
        self.conditioning_ = tuple(cols)
        X = (
            np.column_stack([self._features(lengths, {c: np.asarray(dna[c], float)})[c] for c in cols])
            if cols
            else np.zeros((len(shapes), 0))
        )
        self.cond_mean_, self.cond_std_ = X.mean(axis=0), np.where(X.std(axis=0) > 0, X.std(axis=0), 1.0)
        self.cond_ = (X - self.cond_mean_) / self.cond_std_
        self._fitted = True
        return self

    @staticmethod
    def _features(lengths: np.ndarray, values: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """V/A and the equivalent diameter as fractions of the ``lengths`` ellipsoid's (size-free:
        a clone of any size draws parents of its roughness and fullness); other columns as they are."""
        sized = {c: v for c, v in values.items() if c in SIZED_COLUMNS}
        out = {c: np.asarray(v, float) for c, v in values.items() if c not in SIZED_COLUMNS}
        out.update(shape_fractions(lengths, sized) if sized else {})
        return out

    def weights(self, targets: Mapping[str, float]) -> np.ndarray:
        """Gaussian kernel weights of the parents on the conditioning targets present (V/A and the
        diameter only with the target lengths a, b, c)."""
        n = len(self.coefficients_)
        has_lengths = all(c in targets for c in ("a", "b", "c"))
        use = [
            i
            for i, c in enumerate(self.conditioning_)
            if c in targets and np.isfinite(targets[c]) and (has_lengths or c not in SIZED_COLUMNS)
        ]
        if not use:
            return np.full(n, 1.0 / n)
        lengths = np.array([targets[c] for c in ("a", "b", "c")], float) if has_lengths else np.ones(3)
        feats = self._features(lengths, {self.conditioning_[i]: float(targets[self.conditioning_[i]]) for i in use})
        t = (np.array([feats[self.conditioning_[i]] for i in use]) - self.cond_mean_[use]) / self.cond_std_[use]
        d2 = np.sum((self.cond_[:, use] - t) ** 2, axis=1)
        w = np.exp(-0.5 * (d2 - d2.min()) / self.params.bandwidth**2)
        return w / w.sum()

    def draw_field(self, targets: Mapping[str, float], rng: np.random.Generator, weights: np.ndarray | None = None) -> np.ndarray:
        """One canonical field for these targets: a parent drawn by weight, its coefficients jittered."""
        self._require_fitted()
        w = self.weights(targets) if weights is None else weights
        z = self.coefficients_[rng.choice(len(w), p=w)]
        centred = self.coefficients_ - w @ self.coefficients_
        spread = np.sqrt(np.maximum(w @ centred**2, 0.0))
        z = z + self.params.jitter * spread * rng.standard_normal(len(z))
        return self.mean_ + z @ self.modes_

    def candidate_error(self, field: np.ndarray, lengths: np.ndarray, targets: Mapping[str, float]) -> float:
        """Squared relative misses of V/A and equivalent diameter of this field's surface scaled to
        ``lengths`` (every part of its zero level; inf where it has no inside)."""
        try:
            verts, faces = zero_level(field, self.params.grid)
        except ShapeError:
            return np.inf
        extents = verts.max(axis=0) - verts.min(axis=0)
        volume, area = volume_and_area(verts * (lengths / extents), faces)
        err = 0.0
        if "volume_surface_ratio" in targets:
            err += (volume / area / float(targets["volume_surface_ratio"]) - 1.0) ** 2
        if "equivalent_diameter" in targets:
            err += (np.cbrt(6.0 * volume / np.pi) / float(targets["equivalent_diameter"]) - 1.0) ** 2
        return err

    def grow(self, targets: Mapping[str, float], rng: np.random.Generator) -> Shape:
        self._require_fitted()
        missing = [c for c in ("a", "b", "c") if c not in targets]
        if missing:
            raise InputError(f"the sdf_modes embryo needs the principal lengths a, b, c among the targets; missing {missing}")
        lengths = np.array([targets["a"], targets["b"], targets["c"]], float)
        w = self.weights(targets)
        fields = [self.draw_field(targets, rng, w)]
        if self.params.candidates > 1 and ("volume_surface_ratio" in targets or "equivalent_diameter" in targets):
            fields += [self.draw_field(targets, rng, w) for _ in range(self.params.candidates - 1)]
            errors = np.array([self.candidate_error(f, lengths, targets) for f in fields])
            fields = [fields[i] for i in np.argsort(errors, kind="stable") if np.isfinite(errors[i])] or fields[:1]
        clone = self.field_shape(fields[0], lengths)
        if len(fields) > 1:
            clone = clone.with_siblings(partial(self.field_shape, f, lengths) for f in fields[1:])
        return clone

    def field_shape(self, field: np.ndarray, lengths: np.ndarray) -> BandedShape:
        """The zero level of one canonical field scaled so that the clone's own extents are
        ``lengths`` (the field's box maps to the parent's half-extents)."""
        mesh = field_mesh(field, self.params.grid, np.ones(3))
        extents = mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)
        vertices = (mesh.vertices - mesh.vertices.mean(axis=0)) * (lengths / extents)
        return BandedShape(mesh=trimesh.Trimesh(vertices, mesh.faces, process=False), meta={"embryo": "sdf_modes"})
