"""The GSC embryo: a radius field on the spherical mesh, scaled to the sampled principal lengths."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property, lru_cache
from typing import Literal

import numpy as np
from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import InputError, ShapeError
from shapeclone.geometry.inertia import batch_volume_area
from shapeclone.geometry.levelset import LevelSet
from shapeclone.interfaces import Embryo, Params
from shapeclone.shape import Shape, frozen_value

from ..geometry.ellipsoid import shape_fractions  # noqa: F401 - re-exported
from ..geometry.sphere_mesh import sphere_mesh
from .radii import (
    band_energies,
    banded_weighted_gaussian_radii,
    cross_validated_bandwidth,
    ellipsoid_radius,
    gaussian_radii,
    kernel_weights,
    loop_subdivision_operator,
    node_correlations,
    normalised_radii,
    spectral_bands,
    thesis_radii,
    weighted_gaussian_radii,
)
from .star_sdf import fast_levelset

trimesh = module("trimesh")

CONDITIONING_COLUMNS = ("volume_surface_ratio", "equivalent_diameter", "roundness", "convexity")


class CloneShape(Shape):
    """A clone mesh whose level set uses the banded fast kernel (grains.embryo.star_sdf, compiled):
    exact distance within 2 spacings of the surface, exact sign everywhere, distance through the
    nearest band point beyond; honours ``levelset_resolution`` and ``levelset_padding``.

    ``alternatives`` (k, n_vertices, 3), when set by the embryo (:meth:`with_alternatives`), holds
    sibling surfaces on the same topology grown for the same targets (row 0 is this mesh); a
    polisher may pick among them."""

    alternatives: np.ndarray | None = None

    @cached_property
    def levelset(self) -> LevelSet:
        return fast_levelset(self.mesh.vertices, self.mesh.faces, self.levelset_resolution, self.levelset_padding)

    def with_vertices(self, vertices: np.ndarray, meta: dict | None = None) -> CloneShape:
        """Same topology, new vertex positions (no re-validation: callers keep the star shape)."""
        mesh = trimesh.Trimesh(np.asarray(vertices, float), self.mesh.faces, process=False)
        return CloneShape(
            mesh=mesh,
            meta=dict(self.meta if meta is None else meta),
            levelset_resolution=self.levelset_resolution,
            levelset_padding=self.levelset_padding,
            validate=False,
        )

    def with_alternatives(self, alternatives: np.ndarray | None) -> CloneShape:
        """This clone with other sibling surfaces (None: none), sharing everything else."""
        return self._derive(alternatives=None if alternatives is None else frozen_value(np.asarray(alternatives, float)))


def target_lengths(targets: Mapping[str, float], intermediate_fraction: float) -> np.ndarray:
    """(a, b, c) from the targets: a, b, c when given; else a = c / aspect_ratio and
    b = elongation * a, or c / flatness, or c + f (a - c) with f the parents' median fraction."""
    if "c" not in targets:
        raise InputError(
            f"embryo targets need 'c' (the shortest principal length); got {', '.join(targets)}: add 'c' to the sampler's columns"
        )
    c = float(targets["c"])
    if "a" in targets:
        a = float(targets["a"])
    elif "aspect_ratio" in targets:
        a = c / float(targets["aspect_ratio"])
    else:
        raise InputError(f"embryo targets need 'a' or 'aspect_ratio'; got {', '.join(targets)}")
    if "b" in targets:
        b = float(targets["b"])
    elif "elongation" in targets:
        b = float(targets["elongation"]) * a
    elif "flatness" in targets:
        b = c / float(targets["flatness"])
    else:
        b = c + intermediate_fraction * (a - c)
    L = np.array([a, b, c])
    if not np.all(np.isfinite(L)) or L.min() <= 0:
        raise ShapeError(f"target principal lengths {L} are not positive")
    return L


def non_star_parents_problem(who: str, vector: str, ids: list[str], n: int) -> str:
    """The refusal of parents with no radius field: their rays from the centroid miss the solid."""
    shown = ", ".join(ids[:10]) + (f", … ({len(ids) - 10} more)" if len(ids) > 10 else "")
    return (
        f"{who}: {len(ids)} of {n} parents have no radius field ({vector} non-positive or non-finite: their "
        f"centroid lies outside the solid): {shown}. The spherical "
        f"embryo holds star-shaped shapes only; use embryo: sdf_modes, which holds any closed shape, or drop "
        f"these parents"
    )


def is_star_shaped(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray) -> bool:
    """True when every triangle faces away from ``centre`` (positive orientation seen from it):
    then the radial projection of the closed spherical-topology mesh is one-to-one."""
    t = np.asarray(vertices)[faces] - centre
    return bool(np.all(np.einsum("ij,ij->i", np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), t[:, 0]) > 0))


def target_match_cost(
    volumes: np.ndarray, areas: np.ndarray, targets: Mapping[str, float], volume_surface_aim: float | None = None
) -> np.ndarray | None:
    """Sum of squared log ratios of each surface's V/A (to ``volume_surface_aim``, default the
    target) and equivalent diameter (6V/pi)^(1/3) to the targets present; None when neither is a
    target. The one ranking of candidate surfaces, shared by the embryo's selection and the
    polisher's sibling choices."""
    vol = np.clip(np.asarray(volumes, float), 1e-300, None)
    cost = np.zeros(len(vol))
    used = False
    if "volume_surface_ratio" in targets:
        aim = float(targets["volume_surface_ratio"]) if volume_surface_aim is None else float(volume_surface_aim)
        cost += np.log((vol / np.asarray(areas, float)) / aim) ** 2
        used = True
    if "equivalent_diameter" in targets:
        cost += np.log(np.cbrt(6.0 * vol / np.pi) / float(targets["equivalent_diameter"])) ** 2
        used = True
    return cost if used else None


# conditioning columns read from the target lengths themselves (b/a, c/b), sampled or not
LENGTH_RATIOS = ("elongation", "flatness")


class SphericalMeshEmbryo(Embryo):
    """GSC spherical-mesh embryo (thesis section 2.3), made exact.

    Fit: each parent's radius field on the nodes of the ``azimuthal`` x (``polar`` + 2) mesh,
    size-free, so shape and size separate (``radius_frame``): ``affine`` (default) = the field of
    the parent mapped onto the unit sphere by its principal-length ellipsoid (DNA vector
    ``affine_node_radii``); ``radial`` (the thesis) = the node radii (``node_radii``, along the node
    directions in the principal frame) divided by the radius of that ellipsoid along the same
    direction. The node-neighbour correlations of the field (thesis Table 2) are measured.
    Why affine: a radial ratio field describes an elongated grain's relief on directions bunched
    towards its long axis, and a field drawn from many parents then keeps the wrong extent on
    another ellipsoid. Measured (500 synthetic parents / 500 clones, 200 snow clones, seed 2018):
    convexity std error 111 -> 19 % and largest correlation change 0.45 -> 0.30 on the synthetic
    parents (whose grains are stretched spheres with relief); snow acceptance 76 -> 88 %.
    Grow: a normalised field is drawn (``radii_mode``: ``thesis`` = per-node independent draws
    then the correlation-weighted average with the 4 grid neighbours; ``gaussian`` = one
    correlated draw of the whole field with the parents' exact node covariance), multiplied by
    the ellipsoid of the target lengths (a, b, c, or a = c / aspect_ratio and b from elongation /
    flatness / the parents' median (b - c)/(a - c); affine: node u at rho(u) (L/2) * u, radial:
    at rho(u) r_ellipsoid(u) u), and meshed on the fixed spherical topology
    (closed, star-shaped). With ``match_lengths`` the mesh is then stretched along its own
    principal axes so its principal lengths equal the targets exactly (``length_iterations``
    fixed-point passes). With ``candidates`` > 1, that many fields are drawn and the one whose
    star mesh has the V/A and equivalent diameter nearest the targets is kept (a cheap,
    vectorised conditioning of the field on the sampled V/A and size, which the thesis left to
    rejection by its quality control); all candidates are kept on the clone as ``alternatives``
    so the polisher can re-select after smoothing. Returns a :class:`CloneShape` (fast level set).

    Conditioning (``condition_on``, gaussian mode): the normalised field carries the grain's
    roughness, which on real grains depends on the targets (snow: V/A over the V/A of the
    principal-length ellipsoid correlates -0.68 with log a — large grains are rougher). A field
    drawn from all parents alike makes large clones too smooth, so their V/A misses the target and
    the V/A check rejects large targets 3x more often than small ones (measured), shrinking the
    accepted a, b, c. So the field is drawn from the parents weighted by a Gaussian kernel
    (``condition_bandwidth`` standard deviations) in the size-free fractions of the target
    (:func:`shape_fractions`: V/A and volume over those of the target-length ellipsoid) against
    each parent's own: weighted mean and unbiased weighted covariance (exact, no factorisation).
    Elongation and flatness (b/a, c/b of the target lengths) are conditioned on too: the same
    relief on flatter axes makes sharper rims, so a flat target drawing the fields of round
    parents came out sharper than its roundness target and had to be smoothed (and made convex)
    more, while a round target drawing flat parents' smoother fields came out too round (measured
    on 500 synthetic parents / 2500 clones: largest correlation change 0.270 -> 0.193, the
    flatness~convexity tie gone; convexity mean error 0.31 -> 0.20 %, but convexity's std error
    19 -> 32 %, as fewer parents carry each draw; snow: convexity's mean comes to its band's edge,
    3.74 -> 3.10 %, KS p 0.02 -> 0.05).
    """

    class Params(Params):
        azimuthal_zones: int = Field(28, ge=4, le=512, description="nodes per ring (thesis 2.0: 28)")
        polar_zones: int = Field(18, ge=1, le=512, description="rings between the poles (thesis 2.0: 18)")
        radii_mode: Literal["thesis", "gaussian"] = Field("gaussian", description="how the normalised radius field is drawn")
        radius_frame: Literal["affine", "radial"] = Field(
            "affine", description="size-free field: 'affine' (parent mapped onto the unit sphere) or 'radial' (the thesis)"
        )
        match_lengths: bool = Field(True, description="stretch along the principal axes so a, b, c hit the targets")
        length_iterations: int = Field(2, ge=1, le=10, description="fixed-point passes of the length matching")
        subdivisions: int = Field(0, ge=0, le=3, description="Loop subdivisions of the node mesh (0: the thesis's faceted mesh)")
        candidates: int = Field(
            64,
            ge=1,
            le=4096,
            description="radius fields drawn per grow; the one nearest the V/A and volume targets is kept (1: the thesis)",
        )
        volume_surface_bias: float = Field(
            0.0,
            ge=-0.5,
            le=0.5,
            description="relative V/A the polisher is expected to add; candidates aim at target / (1 + bias)",
        )
        condition_on: list[
            Literal["volume_surface_ratio", "equivalent_diameter", "roundness", "convexity", "elongation", "flatness"]
        ] = Field(
            ["volume_surface_ratio", "equivalent_diameter", "roundness", "elongation", "flatness"],
            description="targets the radius field is conditioned on ([]: every parent alike; docs/cloning.md#embryo)",
        )
        condition_roundness: Literal["measured", "on_mesh"] = Field(
            "measured",
            description="parents' roundness the kernel compares with the target: their DNA's, or their field's on this mesh",
        )
        condition_bandwidth: float = Field(
            0.5, gt=0.0, le=100.0, description="width of the conditioning kernel, in standard deviations across the parents"
        )
        length_ratio_bandwidth: float | None = Field(
            None,
            gt=0.0,
            le=100.0,
            description="kernel width for elongation and flatness, in standard deviations (None: condition_bandwidth)",
        )
        condition_draw: Literal["kernel", "banded"] = Field(
            "kernel", description="conditioned draw: 'kernel' (weighted parents' deviations) or 'banded' (docs/cloning.md#embryo)"
        )
        spectral_band_count: int = Field(8, ge=1, le=64, description="bands of mesh-Laplacian eigenvectors in the 'banded' draw")
        condition_prior_parents: float = Field(
            10.0,
            ge=0.0,
            le=1e6,
            description="pseudo-parents shrinking the 'banded' draw's kernel statistics towards the population's",
        )
        condition_bandwidth_select: Literal["fixed", "cross_validated"] = Field(
            "fixed", description="'fixed': condition_bandwidth; 'cross_validated': chosen per column set by leave-one-out"
        )
        condition_min_parents: float = Field(
            0.0,
            ge=0.0,
            le=1e6,
            description="widen the kernel per target until this many parents carry its weight (0: fixed bandwidth)",
        )
        min_radius_fraction: float = Field(
            0.05, gt=0.0, lt=1.0, description="floor of a normalised radius (keeps the mesh star-shaped)"
        )

    def fit(self, parents) -> SphericalMeshEmbryo:
        dna = parents.dna
        who = self.name or "spherical_mesh"
        vector = "affine_node_radii" if self.params.radius_frame == "affine" else "node_radii"
        if dna is None or vector not in dna.vectors:
            fix = (
                " (it writes both node_radii and affine_node_radii), or set radius_frame: radial to use node_radii"
                if vector == "affine_node_radii"
                else ""
            )
            raise InputError(
                f"{who}: the parents' DNA has no {vector!r} vector; measure the parents with the node_radii descriptor{fix}"
            )
        for col in ("a", "b", "c"):
            if col not in dna.columns:
                raise InputError(f"{who}: the parents' DNA has no column {col!r}; add the principal_lengths descriptor")
        self.mesh_ = sphere_mesh(self.params.azimuthal_zones, self.params.polar_zones)
        R = np.asarray(dna.vectors[vector], float)
        if R.ndim != 2 or R.shape[1] != self.mesh_.n_nodes:
            raise InputError(
                f"{who}: {vector} has {R.shape[-1]} nodes per parent but the {self.params.azimuthal_zones} x "
                f"({self.params.polar_zones} + 2) mesh has {self.mesh_.n_nodes}; measure node_radii on the same mesh "
                f"or set azimuthal_zones/polar_zones to match"
            )
        L = dna.matrix(["a", "b", "c"])
        self.rho_ = R.copy() if vector == "affine_node_radii" else normalised_radii(R, L, self.mesh_.directions)
        bad = ~np.all(np.isfinite(self.rho_) & (self.rho_ > 0), axis=1)
        if bad.any():
            raise InputError(non_star_parents_problem(who, vector, [dna.ids[i] for i in np.flatnonzero(bad)], len(bad)))
        self.neighbours_ = self.mesh_.grid_neighbours()
        if self.params.subdivisions:
            self.subdivision_, self.faces_ = _subdivision(
                self.params.azimuthal_zones, self.params.polar_zones, self.params.subdivisions
            )
        else:
            self.faces_ = self.mesh_.faces
        self.weights_ = node_correlations(self.rho_, self.neighbours_)
        if self.params.condition_draw == "banded" or self.params.condition_bandwidth_select == "cross_validated":
            self.spectral_basis_, self.spectral_band_ = spectral_bands(
                self.mesh_.n_nodes, self.mesh_.faces, self.params.spectral_band_count
            )
        self.condition_bandwidth_ = {}  # conditioning columns -> bandwidth (cross-validated, cached)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = (L[:, 1] - L[:, 2]) / (L[:, 0] - L[:, 2])
        frac = frac[np.isfinite(frac)]
        self.intermediate_fraction_ = float(np.median(frac)) if len(frac) else 0.5
        present = {c: np.asarray(dna[c], float) for c in self.params.condition_on if c in dna.columns and c not in LENGTH_RATIOS}
        if "roundness" in present and self.params.condition_roundness == "on_mesh":
            present["roundness"] = self.roundness_on_mesh(L)
        self.condition_ratios_ = [c for c in self.params.condition_on if c in LENGTH_RATIOS]
        self.condition_features_ = shape_fractions(L, present, self.condition_ratios_)
        self._fitted = True
        return self

    def roundness_on_mesh(self, lengths: np.ndarray) -> np.ndarray:
        """(n_parents,) Wadell roundness of each parent's own field grown on this mesh at its own
        principal lengths (``lengths`` (n, 3)), measured as a raw clone is (its level set at the
        clone's default resolution)."""
        from grains.descriptors.roundness import wadell_roundness

        return np.array([wadell_roundness(self.field_shape(rho, L)) for rho, L in zip(self.rho_, np.asarray(lengths, float))])

    def field_shape(self, field: np.ndarray, lengths: np.ndarray, **levelset: int) -> CloneShape:
        """One size-free field (n_nodes,) grown on this mesh at ``lengths`` (a, b, c), as is: no
        length matching, no selection (e.g. a parent rebuilt from its own field). ``levelset``:
        levelset_resolution / levelset_padding."""
        verts = self.surface(self.node_vertices(field, lengths))
        return CloneShape(mesh=trimesh.Trimesh(verts, self.faces_, process=False), validate=False, **levelset)

    def parent_weights(self, targets: Mapping[str, float], lengths: np.ndarray) -> np.ndarray | None:
        """Kernel weights of the parents for these targets (see the class docstring), or None when
        no conditioning column is both fitted and a target."""
        cols = [c for c in self.condition_features_ if c in targets or c in self.condition_ratios_]
        if not cols:
            return None
        target = shape_fractions(lengths, {c: float(targets[c]) for c in cols if c not in LENGTH_RATIOS}, self.condition_ratios_)
        features = np.column_stack([self.condition_features_[c] for c in cols])
        bandwidth = self.bandwidth_for(tuple(cols))
        if np.isinf(bandwidth):
            return None  # the parents' roughness does not depend on these fractions: every parent alike
        # the length ratios at their own (relative) width
        ratio_width = self.params.length_ratio_bandwidth
        scales = None if ratio_width is None else np.array([ratio_width / bandwidth if c in LENGTH_RATIOS else 1.0 for c in cols])
        return kernel_weights(
            features, np.array([float(target[c]) for c in cols]), bandwidth, self.params.condition_min_parents, scales
        )

    def bandwidth_for(self, cols: tuple[str, ...]) -> float:
        """The conditioning bandwidth for these columns: ``condition_bandwidth``, or with
        ``condition_bandwidth_select='cross_validated'`` the one
        :func:`grains.embryo.radii.cross_validated_bandwidth` picks for predicting the parents'
        per-band log roughness energy (inf: no conditioning), computed once per column set."""
        if self.params.condition_bandwidth_select == "fixed":
            return float(self.params.condition_bandwidth)
        if cols not in self.condition_bandwidth_:
            features = np.column_stack([self.condition_features_[c] for c in cols])
            energy = band_energies(self.rho_ - self.rho_.mean(axis=0), self.spectral_basis_, self.spectral_band_)
            candidates = np.r_[np.geomspace(0.125, 8.0, 13), np.inf]
            self.condition_bandwidth_[cols], _ = cross_validated_bandwidth(features, np.log(energy + 1e-300), candidates)
        return self.condition_bandwidth_[cols]

    def radius_fields(self, rng: np.random.Generator, k: int = 1, weights: np.ndarray | None = None) -> np.ndarray:
        """(k, n_nodes) normalised radius fields; ``weights`` (gaussian mode) weight the parents."""
        self._require_fitted()
        if self.params.radii_mode == "thesis":
            rho = np.vstack([thesis_radii(self.rho_, self.neighbours_, self.weights_, rng) for _ in range(k)])
        elif weights is not None and self.params.condition_draw == "banded":
            rho = banded_weighted_gaussian_radii(
                self.rho_, weights, self.spectral_basis_, self.spectral_band_, self.params.condition_prior_parents, rng, k
            )
        elif weights is not None:
            rho = weighted_gaussian_radii(self.rho_, weights, rng, k)
        else:
            rho = gaussian_radii(self.rho_, rng, k)
        return np.maximum(rho, self.params.min_radius_fraction)

    def node_vertices(self, fields: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """Node positions (k, n_nodes, 3), principal frame, of size-free fields (k, n_nodes) put on
        the ellipsoid of ``lengths`` (a, b, c): affine frame rho(u) (L/2) * u, radial frame
        rho(u) r_ellipsoid(u) u."""
        d = self.mesh_.directions
        L = np.asarray(lengths, float)
        if self.params.radius_frame == "affine":  # the unit sphere's relief, mapped by the ellipsoid
            return np.asarray(fields)[..., None] * (d * (0.5 * L))
        return (np.asarray(fields) * ellipsoid_radius(d, L))[..., None] * d

    def surface(self, node_vertices: np.ndarray) -> np.ndarray:
        """Fine surface vertices (batch (k, n, 3) or one (n, 3)) from node positions."""
        if self.params.subdivisions == 0:
            return node_vertices
        S = self.subdivision_
        if node_vertices.ndim == 2:
            return S @ node_vertices
        k, n, _ = node_vertices.shape
        return (S @ node_vertices.transpose(1, 0, 2).reshape(n, -1)).reshape(S.shape[0], k, 3).transpose(1, 0, 2)

    def select(self, verts: np.ndarray, targets: Mapping[str, float]) -> int:
        """Index of the candidate surface (k, n, 3) whose V/A and equivalent diameter are closest
        (sum of squared log ratios) to the targets present; 0 when neither is a target."""
        if len(verts) == 1:
            return 0
        vol, area = batch_volume_area(verts, self.faces_)
        aim = None
        if "volume_surface_ratio" in targets:
            aim = float(targets["volume_surface_ratio"]) / (1.0 + self.params.volume_surface_bias)
        cost = target_match_cost(vol, area, targets, aim)
        return int(np.argmin(cost)) if cost is not None else 0

    def grow(self, targets: Mapping[str, float], rng: np.random.Generator) -> CloneShape:
        self._require_fitted()
        L = target_lengths(targets, self.intermediate_fraction_)
        weights = self.parent_weights(targets, L) if self.params.radii_mode == "gaussian" else None
        fine = self.surface(self.node_vertices(self.radius_fields(rng, self.params.candidates, weights), L))
        faces = self.faces_
        if self.params.match_lengths:
            # cheap batch pass along the embryo's axes (its x, y, z are the principal directions
            # to within the field's asymmetry), then the exact pass on the chosen surface
            # max and min once each, over a (k, 3, n) copy: numpy reduces the middle axis of
            # (k, n, 3) ~10x slower (0.6 ms per reduction for 64 candidates; np.ptp did four)
            xyz = np.ascontiguousarray(fine.transpose(0, 2, 1))
            hi, lo = xyz.max(axis=2), xyz.min(axis=2)
            ext = hi - lo
            centre = 0.5 * (hi + lo)
            fine = centre[:, None] + (fine - centre[:, None]) * (L / ext)[:, None, :]
        best = self.select(fine, targets)
        order = np.r_[best, np.delete(np.arange(len(fine)), best)]
        fine = fine[order]  # the best raw candidate first
        star_centre = centre[order[0]] * (1.0 - L / ext[order[0]]) if self.params.match_lengths else np.zeros(3)
        if self.params.match_lengths:
            # the radii's origin rides along as an unreferenced extra vertex (it is inside)
            both = match_principal_lengths(np.vstack([fine[0], star_centre]), faces, L, self.params.length_iterations)
            fine[0], star_centre = both[:-1], both[-1]
        verts = fine[0]
        mesh = trimesh.Trimesh(verts, faces, process=False)
        if not is_star_shaped(verts, faces, star_centre):
            raise ShapeError("the embryo is not star-shaped about the origin of its radii")
        shape = CloneShape(mesh=mesh, meta={"targets": dict(targets), "embryo": "spherical_mesh"}, validate=False)
        return shape.with_alternatives(fine if len(fine) > 1 else None)


@lru_cache(maxsize=8)
def _subdivision(azimuthal: int, polar: int, iterations: int):
    m = sphere_mesh(azimuthal, polar)
    return loop_subdivision_operator(m.n_nodes, m.faces, iterations)


def principal_axes_of(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centroid, axes rows ordered longest-first) of the closed mesh, from its inertia."""
    from shapeclone.geometry.inertia import mesh_integrals, principal_frame

    mp = mesh_integrals(vertices, faces)
    f = principal_frame(mp.inertia, mp.centroid)
    return f.centroid, f.axes


def match_principal_lengths(vertices: np.ndarray, faces: np.ndarray, target: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Stretch the mesh along its own principal axes until its principal extents (max - min along
    each axis, as grains.descriptors.principal.principal_lengths measures) equal ``target``
    (a >= b >= c); the affine map keeps the surface closed and star-shaped."""
    v = np.asarray(vertices, float)
    for _ in range(iterations):
        centroid, axes = principal_axes_of(v, faces)
        local = (v - centroid) @ axes.T
        ext = np.ptp(local, axis=0)
        order = np.argsort(-ext)  # longest first, as the targets
        scale = np.ones(3)
        scale[order] = np.asarray(target, float) / ext[order]
        v = (local * scale) @ axes
    return v
