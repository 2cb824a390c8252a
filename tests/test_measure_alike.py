"""Parents are measured on the clones' grid: on the real scan this removes roundness's spurious
dependence on grain size (a resolution artefact at the native 1-voxel spacing)."""
from __future__ import annotations

import numpy as np
import pytest

from shapeclone import create


@pytest.fixture(scope="module")
def snow():
    return create("sources", "xrct").load()


def test_roundness_stops_tracking_size_on_the_clone_grid(snow):
    descriptors = [create("descriptors", n) for n in ("volume_surface", "diameters", "principal_lengths", "roundness")]
    native = snow.measure(descriptors)
    grid = snow.on_grid(45, 2).measure(descriptors)
    r_native = np.corrcoef(native["roundness"], native["equivalent_diameter"])[0, 1]
    r_grid = np.corrcoef(grid["roundness"], grid["equivalent_diameter"])[0, 1]
    # measured once: r = -0.80 natively (small grains span few voxels, so their curvature is
    # coarse), r = -0.07 when every grain is measured on 45³; roundness 0.726 -> 0.636
    assert r_native < -0.6
    assert abs(r_grid) < 0.3
    assert np.mean(grid["roundness"]) == pytest.approx(0.636, abs=0.03)
    # lengths and volumes come from the (unchanged) mesh: identical either way
    assert np.allclose(native["a"], grid["a"]) and np.allclose(native["volume"], grid["volume"])
