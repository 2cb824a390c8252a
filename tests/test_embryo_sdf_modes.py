"""The sdf_modes embryo: a shape model of aligned signed-distance fields that holds non-star shapes."""

import numpy as np
import pytest

from grains.embryo.sdf_modes import SDFModesEmbryo, aligned_field, third_moment_signs
from shapeclone.geometry.levelset import LevelSet
from shapeclone.population import DNA, Population
from shapeclone.shape import Shape


def _grid(n=40, half=2.0):
    u = np.linspace(-half, half, n)
    X, Y, Z = np.meshgrid(u, u, u, indexing="ij")
    return X, Y, Z, u[0], u[1] - u[0]


def torus(R, r, stretch=1.25, n=40):
    """A torus (genus 1) stretched along x; its centroid lies in the hole, outside the solid."""
    X, Y, Z, o, h = _grid(n)
    phi = np.sqrt((np.sqrt((X / stretch) ** 2 + Y**2) - R) ** 2 + Z**2) - r
    return Shape(levelset=LevelSet(phi, np.full(3, o), h))


def egg(n=40, flip=False):
    """An egg-like solid, heavier towards +x (or -x): its third moment fixes the axis sign."""
    X, Y, Z, o, h = _grid(n)
    x = -X if flip else X
    phi = np.sqrt((x / 1.6) ** 2 + (Y / (0.8 + 0.2 * x)) ** 2 + (Z / 0.7) ** 2) - 1.0
    return Shape(levelset=LevelSet(phi, np.full(3, o), h))


def _population(shapes):
    return Population(shapes=shapes, dna=DNA({"roundness": np.linspace(0.5, 0.7, len(shapes))}))


@pytest.mark.slow
def test_third_moment_signs_fix_mirrored_parents_alike():
    rng = np.random.default_rng(0)
    p = rng.exponential(1.0, (2000, 3)) - 1.0  # skewed towards + on every axis
    assert list(third_moment_signs(p)) == [1.0, 1.0, 1.0]
    assert list(third_moment_signs(p * [-1, -1, 1])) == [-1.0, -1.0, 1.0]  # a rotation by 180° about z
    a, b = aligned_field(egg(), 24, 0.3), aligned_field(egg(flip=True), 24, 0.3)
    assert np.abs(a - b).mean() < 0.01  # the same egg turned by 180°: one aligned field


@pytest.mark.slow
def test_tori_clone_into_tori():
    """A family the star-shaped embryo cannot hold (a handle; centroid outside the solid): every
    clone is one closed surface of genus 1 and keeps its target principal lengths."""
    parents = _population([torus(R, r) for R, r in [(1.0, 0.4), (1.1, 0.45), (1.2, 0.35), (1.05, 0.5), (1.15, 0.42)]])
    emb = SDFModesEmbryo(grid=28, jitter=0.5).fit(parents)
    rng = np.random.default_rng(1)
    for _ in range(4):
        targets = {"a": 3.2, "b": 2.6, "c": 0.9, "roundness": 0.6}
        clone = emb.grow(targets, rng)
        mesh = clone.mesh
        assert mesh.is_watertight and mesh.euler_number == 0  # genus 1
        assert np.allclose(mesh.extents, [3.2, 2.6, 0.9], rtol=1e-6)
        assert clone.levelset.values[tuple(np.array(clone.levelset.shape) // 2)] > 0  # the hole at the centre


def test_a_parent_is_rebuilt_from_its_own_modes():
    """With no jitter and a kernel that picks one parent, the clone is that parent again: volume
    within 2 % at the parent's own lengths (the canonical grid's resampling error)."""
    shapes = [torus(R, r) for R, r in [(1.0, 0.4), (1.1, 0.45), (1.2, 0.35)]]
    parents = Population(shapes=shapes, dna=DNA({"roundness": np.array([0.1, 0.5, 0.9])}))
    emb = SDFModesEmbryo(grid=40, jitter=0.0, bandwidth=0.01).fit(parents)
    s = shapes[1]
    a, b, c = s.principal_extents
    clone = emb.grow({"a": a, "b": b, "c": c, "roundness": 0.5}, np.random.default_rng(0))
    assert clone.volume == pytest.approx(s.volume, rel=0.02)


def test_refusals_name_the_problem():
    with pytest.raises(Exception, match="at least 3 parents"):
        SDFModesEmbryo().fit(_population([torus(1.0, 0.4), torus(1.1, 0.4)]))
    emb = SDFModesEmbryo(grid=20).fit(_population([torus(1.0, 0.4), torus(1.1, 0.4), torus(1.2, 0.4)]))
    with pytest.raises(Exception, match="principal lengths a, b, c"):
        emb.grow({"a": 1.0}, np.random.default_rng(0))


def _tori_with_dna(pairs):
    """Tori and their measured DNA (lengths, V/A, diameter) as the clone loop would see them."""
    shapes = [torus(R, r) for R, r in pairs]
    cols = {"a": [], "b": [], "c": [], "volume_surface_ratio": [], "equivalent_diameter": [], "roundness": []}
    for s in shapes:
        a, b, c = s.principal_extents
        for k, v in zip("abc", (a, b, c)):
            cols[k].append(v)
        cols["volume_surface_ratio"].append(s.volume / s.area)
        cols["equivalent_diameter"].append(float(np.cbrt(6 * s.volume / np.pi)))
        cols["roundness"].append(0.5)
    return shapes, Population(shapes=shapes, dna=DNA({k: np.array(v) for k, v in cols.items()}))


def test_volume_surface_conditioning_is_size_free():
    """A target at twice a parent's size with that parent's V/A fraction weights that parent most:
    V/A is read as a fraction of the target-length ellipsoid's, so the draw does not depend on size."""
    shapes, parents = _tori_with_dna([(1.0, 0.25), (1.0, 0.4), (1.0, 0.55)])
    emb = SDFModesEmbryo(grid=20, bandwidth=0.3).fit(parents)
    dna = parents.dna
    for k in range(3):
        t = {c: 2.0 * float(dna[c][k]) for c in ("a", "b", "c", "volume_surface_ratio", "equivalent_diameter")}
        t["roundness"] = 0.5
        assert int(np.argmax(emb.weights(t))) == k


def test_candidates_bring_the_raw_clone_nearer_its_volume_surface_target():
    shapes, parents = _tori_with_dna([(1.0, 0.3), (1.1, 0.45), (1.2, 0.35), (1.05, 0.5), (1.15, 0.4)])
    dna = parents.dna
    t = {c: float(np.median(dna[c])) for c in ("a", "b", "c", "volume_surface_ratio", "equivalent_diameter", "roundness")}
    misses = {}
    for n in (1, 16):
        emb = SDFModesEmbryo(grid=24, jitter=1.0, candidates=n).fit(parents)
        rng = np.random.default_rng(5)
        clones = [emb.grow(t, rng) for _ in range(6)]
        misses[n] = np.median([abs(s.volume / s.area / t["volume_surface_ratio"] - 1) for s in clones])
        assert all(len(s.siblings) == n - 1 for s in clones)
    assert misses[16] < 0.5 * misses[1]
    import pickle

    clone = SDFModesEmbryo(grid=20, candidates=4).fit(parents).grow(t, np.random.default_rng(0))
    back = pickle.loads(pickle.dumps(clone))  # a shipped clone leaves the sibling makers (and the embryo) behind
    assert back.siblings == () and len(pickle.dumps(clone)) < 2_000_000
    sibling = clone.siblings[0]()
    assert np.allclose(sibling.mesh.extents, [t["a"], t["b"], t["c"]], rtol=1e-6)
