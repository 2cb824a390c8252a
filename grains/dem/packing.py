"""Sampling grains for a DEM scene and placing them without overlaps (plain functions).

The thesis lost more than a thousand runs to packings whose grains were too far apart or
overlapping. Here every grain sits at a node of a cubic lattice whose cell is the largest
circumscribed diameter times ``1 + gap``; each grain is jittered inside its cell by at most half the
free gap, so circumscribed spheres - and therefore grains - cannot overlap. The check
:func:`check_no_overlap` verifies this on the placed circumscribed spheres (and the Yade script
checks again that no contact exists after the first step).
"""

from __future__ import annotations

import numpy as np

from shapeclone._lazy import attribute  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import SimulationError

cKDTree = attribute("scipy.spatial", "cKDTree")
Rotation = attribute("scipy.spatial.transform", "Rotation")


def draw_grains(n_shapes: int, n_grains: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the parents to use: all of them (shuffled) when there are enough, else drawn
    with replacement."""
    if n_shapes < 1:
        raise SimulationError("the population has no shapes to pack", phase="sampling")
    if n_shapes >= n_grains:
        return rng.permutation(n_shapes)[:n_grains]
    return rng.integers(0, n_shapes, size=n_grains)


def random_rotations(n: int, rng: np.random.Generator) -> Rotation:
    """n uniformly random 3-D rotations."""
    return Rotation.random(n, random_state=rng)


def lattice_shape(n: int, aspect: float) -> tuple[int, int, int]:
    """Lattice counts (nx, nx, nz) holding n grains whose height/width nz/nx is closest to
    ``aspect`` (log scale), with fewer empty cells breaking ties."""
    best, best_score = (1, 1, n), np.inf
    for nx in range(1, int(np.ceil(n ** (1.0 / 3.0))) + 2):
        nz = int(np.ceil(n / (nx * nx)))
        empty = (nx * nx * nz - n) / (nx * nx * nz)
        score = abs(np.log(nz / nx / aspect)) + 0.5 * empty
        if score < best_score:
            best, best_score = (nx, nx, nz), score
    return best


def jittered_lattice(
    circumradii: np.ndarray, aspect: float, gap: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres for grains with the given circumscribed radii, box min and box max.

    Lattice cell a = 2 r_max (1 + gap); grain i is jittered by up to (a/2 - r_i) per axis, so its
    circumscribed sphere stays inside its own cell. The box is the lattice's outer faces.
    """
    circumradii = np.asarray(circumradii, float)
    n = len(circumradii)
    a = 2.0 * float(circumradii.max()) * (1.0 + gap)
    nx, ny, nz = lattice_shape(n, aspect)
    cells = np.array([(i, j, k) for k in range(nz) for j in range(ny) for i in range(nx)], float)
    cells = cells[rng.permutation(len(cells))[:n]]
    centres = (cells + 0.5) * a
    free = np.maximum(0.5 * a - circumradii, 0.0)[:, None]
    # a cube of half-width free/sqrt(3) keeps the jitter inside the cell's inscribed ball
    centres = centres + rng.uniform(-1.0, 1.0, size=(n, 3)) * free / np.sqrt(3.0)
    box_min = np.zeros(3)
    box_max = np.array([nx, ny, nz], float) * a
    return centres, box_min, box_max


def check_no_overlap(centres: np.ndarray, circumradii: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> None:
    """Raise SimulationError (phase 'packing') if two circumscribed spheres overlap or one
    crosses the box."""
    centres = np.asarray(centres, float)
    r = np.asarray(circumradii, float)
    tree = cKDTree(centres)
    pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs):
        dist = np.linalg.norm(centres[pairs[:, 0]] - centres[pairs[:, 1]], axis=1)
        bad = dist < r[pairs[:, 0]] + r[pairs[:, 1]]
        if bad.any():
            i, j = pairs[bad][0]
            raise SimulationError(
                f"packing: circumscribed spheres of grains {i} and {j} overlap "
                f"(distance {dist[bad][0]:.4g} < {r[i] + r[j]:.4g}); raise packing_gap",
                phase="packing",
                step=0,
            )
    out = (centres - r[:, None] < box_min) | (centres + r[:, None] > box_max)
    if out.any():
        i = int(np.where(out.any(axis=1))[0][0])
        raise SimulationError(f"packing: grain {i} crosses the box walls", phase="packing", step=0)


def random_sequential_packing(
    circumradii: np.ndarray,
    aspect: float,
    solid_fraction: float,
    rng: np.random.Generator,
    attempts_per_grain: int = 200,
    max_box_growth: int = 20,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres for grains with the given circumscribed radii in a box of height/width ``aspect``
    whose volume holds the circumscribed spheres at ``solid_fraction``: random sequential addition,
    largest sphere first, each at the first of up to ``attempts_per_grain`` uniform random positions
    (from ``rng``) where its circumscribed sphere touches no placed one nor the box. When a grain
    finds no place the box grows by 3 % per axis and the addition starts again.

    Why not the lattice: the lattice cell is set by the largest circumscribed sphere, so a
    polydisperse set of elongated grains (the snow scan: r_circ,max ~3 x the mean r_eq) starts
    at porosity ~0.99 and the walls travel ~4 box heights; here the box is as small as the
    circumscribed spheres allow (random sequential addition of polydisperse spheres jams near a
    solid fraction of 0.35-0.4, so 0.3 places every grain at the first or second try).
    (No kept library offers polydisperse random sequential addition: scipy's PoissonDisk is
    monodisperse and Yade's makeCloud runs inside Yade, after the Python-side checks.)
    """
    r = np.asarray(circumradii, float)
    n = len(r)
    if not 0.0 < solid_fraction < 0.5:
        raise SimulationError(
            f"packing_solid_fraction must be in (0, 0.5) (random sequential addition jams near 0.38), got {solid_fraction}",
            phase="packing",
            step=0,
        )
    volume = float(np.sum(4.0 / 3.0 * np.pi * r**3)) / solid_fraction
    width = (volume / aspect) ** (1.0 / 3.0)
    size = np.array([width, width, aspect * width])
    # the box must hold the largest sphere with room to move
    size = np.maximum(size, 2.2 * float(r.max()))
    order = np.argsort(-r, kind="stable")
    r_max = float(r.max())
    for _growth in range(max_box_growth):
        centres = np.full((n, 3), np.nan)
        placed: list[int] = []
        tree, tree_count, in_tree = None, 0, np.zeros(0, np.int64)
        ok = True
        for i in order:
            lo, hi = r[i], size - r[i]
            if np.any(hi <= lo):
                ok = False
                break
            cand = rng.uniform(lo, hi, size=(attempts_per_grain, 3))
            recent = np.asarray(placed[tree_count:], np.int64)
            free = np.ones(attempts_per_grain, bool)
            if len(recent):  # placed since the tree was built: checked directly
                d = np.linalg.norm(cand[:, None, :] - centres[recent][None, :, :], axis=2)
                free &= np.all(d >= r[recent][None, :] + r[i], axis=1)
            hit = []
            for k in np.flatnonzero(free):
                if tree is not None:
                    near = tree.query_ball_point(cand[k], r[i] + r_max)
                    if near:
                        js = in_tree[np.asarray(near, np.int64)]
                        if np.any(np.linalg.norm(centres[js] - cand[k], axis=1) < r[js] + r[i]):
                            continue
                hit = [k]  # the first free candidate is enough
                break
            if not hit:
                ok = False
                break
            centres[i] = cand[hit[0]]
            placed.append(int(i))
            if len(placed) - tree_count >= 64:
                in_tree = np.asarray(placed, np.int64)
                tree, tree_count = cKDTree(centres[in_tree]), len(placed)
        if ok:
            return centres, np.zeros(3), size
        size = size * 1.03
    raise SimulationError(
        f"packing: random sequential addition could not place {n} grains after growing the box "
        f"{max_box_growth} times; lower packing_solid_fraction (got {solid_fraction})",
        phase="packing",
        step=0,
    )
