"""``clone.levelset_resolution: parents``: the clone grid spaced at the parents' scan voxel."""

from __future__ import annotations

import pytest
import trimesh

from shapeclone.cloning import CloneSettings, parents_resolution
from shapeclone.errors import InputError
from shapeclone.population import Population
from shapeclone.shape import Shape


def _boxes(extents, voxel_size=None):
    meta = {} if voxel_size is None else {"voxel_size": voxel_size}
    return Population(shapes=[Shape(mesh=trimesh.creation.box(extents=(e, 0.6 * e, 0.4 * e)), meta=meta) for e in extents])


@pytest.mark.parametrize(
    "extents,voxel,padding,expected",
    [
        ((20.0, 24.0, 30.0), 1.0, 2, 24 + 1 + 4),  # median extent 24 voxels: 24 cells + the node + 2 x 2 padding
        ((20.0, 24.0, 30.0), 0.5, 2, 48 + 1 + 4),  # a finer scan: twice the cells
        ((20.0, 24.5, 30.0), 1.0, 3, 25 + 1 + 6),  # a part voxel is one more cell
        ((20.0, 24.0, 30.0), 0.1, 2, 64),  # bounded above
        ((2.0, 3.0, 4.0), 1.0, 2, 16),  # and below
    ],
)
def test_the_grid_spaces_the_median_parent_at_its_scan_voxel(extents, voxel, padding, expected):
    assert parents_resolution(_boxes(extents, voxel), padding) == expected


def test_parents_without_a_scan_voxel_get_the_default_grid():
    assert parents_resolution(_boxes((20.0, 24.0))) == 45
    mixed = Population(shapes=[*_boxes((20.0,), 1.0).shapes, *_boxes((24.0,)).shapes])
    assert parents_resolution(mixed) == 45


def test_settings_resolve_parents_and_keep_a_number():
    parents = _boxes((20.0, 24.0, 30.0), 1.0)
    s = CloneSettings(levelset_resolution="parents")
    assert s.resolved(parents).levelset_resolution == 29 and s.levelset_resolution == "parents"
    fixed = CloneSettings(levelset_resolution=40)
    assert fixed.resolved(parents) is fixed


@pytest.mark.parametrize("value", [7, 513, "voxel"])
def test_a_bad_resolution_is_refused_naming_the_field(value):
    with pytest.raises(InputError, match="clone.levelset_resolution"):
        CloneSettings(levelset_resolution=value)


def test_the_preflight_counts_the_largest_grid_parents_can_give(tmp_path):
    from shapeclone import config, resources

    run = config.load(None, [f"output={tmp_path / 'o'}"])
    assert run.config.clone.levelset_resolution == "parents"
    est = resources.estimate_run(run.config, ["extract", "clone"])
    assert est.memory == resources.clone_memory_bytes(64, run.config.clone.workers) + resources.WORKER_BASE_BYTES
