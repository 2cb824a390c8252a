"""Parents are measured on the clones' grid: on the real scan this removes roundness's spurious
dependence on grain size (a resolution artefact at the native 1-voxel spacing)."""

from __future__ import annotations

import numpy as np
import pytest

from shapeclone import create
from shapeclone.population import Population

pytestmark = pytest.mark.slow  # clones and parents on three grids of the bundled scan

ALIKE = 1e-9  # roundness of a clone by its own level-set kernel and by the parents' (banded signed distance)


@pytest.fixture(scope="module")
def snow():
    return create("sources", "xrct").load()


def test_roundness_reads_alike_natively_and_on_the_clone_grid(snow):
    descriptors = [create("descriptors", n) for n in ("volume_surface", "diameters", "principal_lengths", "roundness")]
    native = snow.measure(descriptors)
    grid = snow.on_grid(45, 2).measure(descriptors)
    r_native = np.corrcoef(native["roundness"], native["equivalent_diameter"])[0, 1]
    r_grid = np.corrcoef(grid["roundness"], grid["equivalent_diameter"])[0, 1]
    # measured once: r = -0.61 natively, -0.88 on 45³ (a small grain spans few voxels of the scan,
    # so its mesh carries less of the sintered detail whatever grid reads it); mean roundness
    # 0.428 natively, 0.389 on 45³: the corner radius is read at a fixed number of spacings, and the
    # native grids (18-40 voxels across) are coarser than 45³, so the two routes differ by 0.04
    assert r_native < -0.4 and r_grid < -0.7
    assert np.mean(grid["roundness"]) == pytest.approx(0.389, abs=0.02)
    assert np.mean(native["roundness"]) - np.mean(grid["roundness"]) == pytest.approx(0.039, abs=0.02)
    # lengths and volumes come from the (unchanged) mesh: identical either way
    assert np.allclose(native["a"], grid["a"]) and np.allclose(native["volume"], grid["volume"])


@pytest.fixture(scope="module")
def small_chain(snow):
    """The default chain's stages, loosened (3 % V/A check), and 16 of the scan's parents."""
    from shapeclone import config

    run = config.load(None, ["quality_control.0.tolerance=0.03"])
    return run, Population(shapes=snow.shapes[:16], name="parents", length_unit=snow.length_unit)


@pytest.mark.parametrize("resolution", [30, 45, 60])
def test_clones_store_and_are_measured_on_the_grid_parents_are_measured_on(small_chain, resolution, tmp_path):
    from shapeclone import config
    from shapeclone.cloning import Cloner, CloneSettings
    from shapeclone.io.store import StoreWriter, read_shapes

    run, parents = small_chain
    s = config.validate(run.raw).stages
    measured = parents.on_grid(resolution, 2)  # as pipeline.measure_parents does
    assert all(p.levelset.shape == (resolution,) * 3 for p in measured)
    measured.measure(s["descriptors"])
    cloner = Cloner(
        s["sampler"],
        s["embryo"],
        s["polisher"],
        s["quality_controls"],
        s["descriptors"],
        CloneSettings(count=2, levelset_resolution=resolution),
    ).fit(measured)
    with StoreWriter(tmp_path / "clones.h5") as w:
        made = cloner.clone(2, seed=5, progress=False, on_clone=w.append)
    roundness = next(d for d in s["descriptors"] if "roundness" in d.columns)
    back = read_shapes(tmp_path / "clones.h5")
    assert len(back) == 2
    for clone, stored in zip(made.population.shapes, back):
        # fit_grid: a cubic grid of `resolution` points per axis, the longest extent spanning resolution - 1 - 2 * padding cells
        assert stored.levelset.shape == (resolution,) * 3
        assert stored.levelset.spacing == pytest.approx(
            float(np.ptp(stored.mesh.vertices, axis=0).max()) / (resolution - 5), rel=1e-6
        )
        recorded = stored.meta["descriptors"]["roundness"]
        assert roundness.compute(stored)["roundness"] == pytest.approx(recorded, abs=1e-12)
        # the polisher measured the roundness it reached on that same grid
        assert clone.meta["polish"]["roundness"] == pytest.approx(recorded, abs=1e-12)
        # measured as a parent is (its mesh re-gridded by Population.on_grid's banded kernel): the same roundness
        as_parent = Population(shapes=[stored]).on_grid(resolution, 2).measure([roundness])["roundness"][0]
        assert as_parent == pytest.approx(recorded, abs=ALIKE)
