"""Machine parts of a seeded generator: plates, washers and L-brackets with 0-3 through holes.

Each part is a signed-distance function composed of rounded boxes, an annulus of revolution and
cylinders (union = min, through hole = max with the negated cylinder), sampled on a regular grid
and meshed at its zero level (scikit-image marching cubes), then turned into a random pose. The
fillet radius of the outer edges varies per part (hole rims stay sharp). Genus = number of through
holes (a washer: 1). A member with a hole is not star-shaped from its centroid; a washer's
centroid lies outside the solid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapeclone._lazy import module
from shapeclone.population import Population
from shapeclone.shape import Shape

measure = module("skimage.measure")
trimesh = module("trimesh")
Rotation = module("scipy.spatial.transform").Rotation

KINDS = ("plate", "washer", "bracket")


def rounded_box(p: np.ndarray, half: np.ndarray, radius: float) -> np.ndarray:
    """Signed distance of points (n, 3) to a box of half-sizes ``half`` with edges rounded by ``radius``."""
    q = np.abs(p) - (np.asarray(half, float) - radius)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return outside + np.minimum(q.max(axis=1), 0.0) - radius


def cylinder_z(p: np.ndarray, centre: tuple[float, float], radius: float) -> np.ndarray:
    """Signed distance to an infinite cylinder along z through ``centre`` (x, y)."""
    return np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1]) - radius


def washer(p: np.ndarray, outer: float, inner: float, half_thickness: float, radius: float) -> np.ndarray:
    """Signed distance to an annulus of revolution about z (a rounded rectangle in (rho, z))."""
    rho = np.hypot(p[:, 0], p[:, 1])
    q = np.column_stack([rho - 0.5 * (outer + inner), p[:, 2], np.zeros(len(p))])
    return rounded_box(q, np.array([0.5 * (outer - inner), half_thickness, 1.0]), radius)


def with_holes(d: np.ndarray, p: np.ndarray, centres: list[tuple[float, float]], radius: float) -> np.ndarray:
    for c in centres:
        d = np.maximum(d, -cylinder_z(p, c, radius))
    return d


def hole_centres(n: int, half_length: float, radius: float) -> list[tuple[float, float]]:
    """``n`` hole centres evenly along x, one hole radius plus a margin from the ends."""
    if n == 0:
        return []
    reach = half_length - 2.0 * radius
    return [(float(x), 0.0) for x in (np.linspace(-reach, reach, n) if n > 1 else [0.0])]


@dataclass(frozen=True)
class PartSpec:
    """One part's dimensions (half-sizes, lengths of order 1 before scaling)."""

    kind: str
    holes: int
    width: float  # plate/bracket half-width (y), washer inner radius
    thickness: float  # half-thickness
    fillet: float  # outer-edge radius
    hole_radius: float
    leg: float = 0.0  # bracket upright half-height

    @property
    def genus(self) -> int:
        return 1 if self.kind == "washer" else self.holes

    def field(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (a bound inside) of points (n, 3) in the part's own frame."""
        t, r = self.thickness, self.fillet
        if self.kind == "washer":
            return washer(p, 1.0, self.width, t, r)
        centres = hole_centres(self.holes, 1.0, self.hole_radius)
        d = rounded_box(p, np.array([1.0, self.width, t]), r)
        if self.kind == "bracket":  # an upright at x = +1 rising along +z
            up = p - np.array([1.0 - t, 0.0, self.leg - t])
            d = np.minimum(d, rounded_box(up, np.array([t, self.width, self.leg]), r))
            centres = hole_centres(self.holes, 1.0 - 2.0 * t, self.hole_radius)
            centres = [(x - 2.0 * t, y) for x, y in centres]
        return with_holes(d, p, centres, self.hole_radius)


def draw_spec(rng: np.random.Generator, hole_weights: tuple[float, ...]) -> PartSpec:
    """One part's kind and dimensions."""
    kind = KINDS[rng.choice(3, p=[0.45, 0.2, 0.35])]
    holes = int(rng.choice(len(hole_weights), p=np.asarray(hole_weights) / np.sum(hole_weights)))
    thickness = rng.uniform(0.1, 0.18)
    fillet = rng.uniform(0.2, 0.9) * thickness
    if kind == "washer":
        return PartSpec(kind, 0, rng.uniform(0.4, 0.6), rng.uniform(0.12, 0.3), fillet, 0.0)
    width = rng.uniform(0.4, 0.6)
    if kind == "bracket":
        holes = min(holes, 2)
    # holes wide enough to stay open on a clone's grid, with walls between them
    radius = min(rng.uniform(0.4, 0.55) * width, 0.2 if holes == 3 or kind == "bracket" else 0.3)
    return PartSpec(kind, holes, width, thickness, fillet, radius, rng.uniform(0.35, 0.6) if kind == "bracket" else 0.0)


def part_bounds(spec: PartSpec) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the box holding the part (its own frame)."""
    if spec.kind == "washer":
        return np.array([-1.0, -1.0, -spec.thickness]), np.array([1.0, 1.0, spec.thickness])
    top = 2.0 * spec.leg - spec.thickness if spec.kind == "bracket" else spec.thickness
    return np.array([-1.0, -spec.width, -spec.thickness]), np.array([1.0, spec.width, top])


def part_mesh(spec: PartSpec, resolution: int) -> trimesh.Trimesh:
    """The zero level of the part's field on a grid of ``resolution`` points along its longest side."""
    lo, hi = part_bounds(spec)
    step = (hi - lo).max() / (resolution - 5)
    # a third of a step off the faces: no grid point lies on a flat face (no degenerate triangles)
    start = lo - (2 + 1 / 3) * step
    axes = [np.arange(a, b + 2.5 * step, step) for a, b in zip(start, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    values = spec.field(grid.reshape(-1, 3)).reshape(grid.shape[:3])
    verts, faces, _, _ = measure.marching_cubes(values, 0.0, spacing=(step,) * 3)
    return trimesh.Trimesh(verts + start, faces, process=True)


@dataclass
class MachineParts:
    """A generator of machine parts (the parents of shapeclone_parts.PartsSource)."""

    resolution: int = 72
    size_median: float = 20.0
    size_log_sd: float = 0.15
    hole_weights: tuple[float, ...] = (0.25, 0.35, 0.25, 0.15)

    def shape(self, rng: np.random.Generator) -> Shape:
        spec = draw_spec(rng, self.hole_weights)
        mesh = part_mesh(spec, self.resolution)
        scale = 0.5 * self.size_median * np.exp(self.size_log_sd * rng.standard_normal())
        rotation = Rotation.random(random_state=rng).as_matrix()
        vertices = (mesh.vertices - mesh.center_mass) @ rotation.T * scale
        meta = {"source": "parts", "kind": spec.kind, "holes": spec.holes, "genus": spec.genus}
        return Shape(mesh=trimesh.Trimesh(vertices, mesh.faces, process=False), meta=meta, validate=False)

    def population(self, n: int, rng: np.random.Generator) -> Population:
        shapes = [self.shape(rng).with_meta(id=f"part-{i:04d}") for i in range(n)]
        return Population(shapes=shapes, name="machine_parts", report={"generator": repr(self)})
