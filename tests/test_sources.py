"""Sources: CT segmentation, labelled volumes, mesh folders and stores.

Synthetic volumes hold spheres of known radii (analytic volumes); the real-scan test uses the
bundled snow.tif with figures measured once (see the comments there).
"""

from __future__ import annotations

import numpy as np
import pytest
import tifffile
import trimesh
from scipy import ndimage

from grains.sources.labelled import LabelledVolumeSource
from grains.sources.meshes import MeshFolderSource
from grains.sources.segmentation import binarize, equivalent_diameter, labels_to_shapes, neck_ratios, segment, watershed_split
from grains.sources.store import StoreSource
from grains.sources.xrct import XRCTSource
from shapeclone import registry
from shapeclone.errors import ConfigError, InputError, ShapeError

# Interior spheres (centre, radius) in a 64³ volume: two isolated, one touching pair (centres 15
# apart, radii 8 and 7: they overlap by 0 voxels at the contact plane, so they merge in the mask
# and only the watershed separates them), and one cut by the x = 0 face.
SHAPE = (64, 64, 64)
INTERIOR = [((16, 16, 16), 8.0), ((46, 18, 44), 9.0), ((20, 44, 46), 8.0), ((35, 44, 46), 7.0)]
BORDER = [((5, 46, 14), 8.0)]


def sphere_labels(spheres, shape=SHAPE) -> np.ndarray:
    idx = np.indices(shape, dtype=float)
    labels = np.zeros(shape, np.int32)
    for lab, (c, r) in enumerate(spheres, start=1):
        inside = sum((idx[d] - c[d]) ** 2 for d in range(3)) <= r * r
        labels[inside & (labels == 0)] = lab
    return labels


def sphere_volume(r: float) -> float:
    return 4.0 / 3.0 * np.pi * r**3


@pytest.fixture(scope="module")
def synthetic_ct(tmp_path_factory):
    """A noisy grey-level CT-like volume of the spheres above (grain 30000, pore 10000)."""
    rng = np.random.default_rng(7)
    solid = sphere_labels(INTERIOR + BORDER) > 0
    grey = np.where(solid, 30000.0, 10000.0) + rng.normal(0, 1500, SHAPE)
    path = tmp_path_factory.mktemp("ct") / "spheres.tif"
    tifffile.imwrite(path, np.clip(grey, 0, 65535).astype(np.uint16))
    return path


def test_plugins_are_registered():
    assert registry.get("sources", "xrct") is XRCTSource
    assert registry.get("sources", "labelled") is LabelledVolumeSource
    assert registry.get("sources", "mesh_folder") is MeshFolderSource
    assert registry.get("sources", "store") is StoreSource


def test_xrct_synthetic_spheres(synthetic_ct):
    pop = XRCTSource(path=str(synthetic_ct), voxel_size=0.5, length_unit="mm").load()
    r = pop.report
    assert r["kept"] == len(INTERIOR)
    assert r["dropped_border"] == len(BORDER)
    assert r["dropped_small"] == 0 and r["dropped_invalid"] == 0
    assert pop.length_unit == "mm"
    # Match each shape to its sphere by centroid (physical units: voxel centre i at 0.5*i).
    for c, rad in INTERIOR:
        centre = 0.5 * np.array(c, float)
        shape = min(pop.shapes, key=lambda s: np.linalg.norm(s.centroid - centre))
        assert np.linalg.norm(shape.centroid - centre) < 0.5  # within one voxel
        # Voxelised spheres of radius 7-9 voxels, noisy, grey-smoothed, thresholded and meshed
        # from a 0.7-voxel-smoothed indicator: the mesh is systematically a little small (the
        # digital ball has ~1-2 % fewer voxels than the analytic one and the smoothing shaves
        # ~3 % off convex surfaces); measured errors -1.0 % (r 9) to -5.5 % (r 7).
        error = shape.volume / sphere_volume(0.5 * rad) - 1.0
        assert -0.07 < error < 0.0
        assert shape.mesh.is_watertight
        ls = shape.levelset
        assert ls.spacing == 0.5
        assert ls.inside_fraction_at_border() == 0.0
        # a true signed distance: |grad phi| ~ 1 near the surface
        assert np.median(ls.gradient_norm_near_surface()) == pytest.approx(1.0, abs=0.05)
        assert shape.meta["id"].startswith("spheres-")
        assert shape.meta["source"] == str(synthetic_ct)


def test_segment_splits_touching_pair():
    rng = np.random.default_rng(3)
    solid = sphere_labels(INTERIOR) > 0
    grey = np.where(solid, 1.0, 0.0) + rng.normal(0, 0.05, SHAPE)
    labels = segment(grey, smoothing_sigma=1.0, min_distance=6)
    assert labels.max() == len(INTERIOR)
    # each sphere centre lies in a distinct label
    at_centres = {int(labels[c]) for c, _ in INTERIOR}
    assert len(at_centres) == len(INTERIOR) and 0 not in at_centres


def test_marker_methods_and_neck_ratio():
    # Two balls of radius 8 whose centres are 6 apart: one peanut-shaped grain with a neck of
    # radius sqrt(8² - 3²) = 7.4, ratio 0.93 of the inscribed radius. A too-small min_distance
    # cuts it (high neck ratio); h-maxima markers with h 0.9 do not (the neck is ~0.6 lower).
    peanut = sphere_labels([((24, 32, 32), 8.0), ((30, 32, 32), 8.0)], (56, 64, 64)) > 0
    cut = watershed_split(peanut, markers="peak_local_max", min_distance=3, distance_sigma=0.0)
    assert cut.max() >= 2
    ratios = neck_ratios(cut, ndimage.distance_transform_edt(peanut))
    assert max(ratios.values()) > 0.8
    assert watershed_split(peanut, markers="h_maxima", h=0.9).max() == 1
    # two balls touching at one point (centres 16 apart) are two grains with a thin neck
    pair = sphere_labels([((20, 32, 32), 8.0), ((36, 32, 32), 8.0)], (56, 64, 64)) > 0
    split = watershed_split(pair)
    assert split.max() == 2
    assert max(neck_ratios(split, ndimage.distance_transform_edt(pair)).values()) < 0.3


def test_binarize_fills_enclosed_voids():
    grey = (sphere_labels([((16, 16, 16), 9.0)], (32, 32, 32)) > 0).astype(float)
    grey[14:18, 14:18, 14:18] = 0.0  # a sealed pore inside the grain
    filled, t = binarize(grey, smoothing_sigma=0.0, threshold="otsu")
    assert 0.0 < t < 1.0 and filled[15, 15, 15]
    hollow, _ = binarize(grey, smoothing_sigma=0.0, threshold=0.5, fill_holes=False)
    assert not hollow[15, 15, 15]
    assert filled.sum() - hollow.sum() == 64


def test_labels_to_shapes_report_and_levelset_matches_mesh():
    labels = sphere_labels(INTERIOR + BORDER)
    labels[60:62, 2:4, 30:32] = 9  # an 8-voxel speck: debris
    shapes, report = labels_to_shapes(labels, voxel_size=1.0, min_voxels=50, id_prefix="t")
    hollow = sphere_labels([((16, 16, 16), 9.0)], (32, 32, 32))
    hollow[15:18, 15:18, 15:18] = 0  # a 27-voxel sealed cavity
    (solid,), _ = labels_to_shapes(hollow)
    assert solid.meta["cavity_voxels_filled"] == 27 and solid.mesh.body_count == 1
    assert report["labels_found"] == len(INTERIOR) + len(BORDER) + 1
    assert report["kept"] == len(INTERIOR)
    assert report["border_labels"] == [5]
    assert report["small_labels"] == [9]
    for s in shapes:
        (c, rad) = INTERIOR[s.meta["label"] - 1]
        # exact voxel count of the digital sphere, and the mesh volume 2-4 % below it (measured
        # -2.3 % to -3.9 %: the 0.7-voxel surface smoothing shaves convex surfaces)
        assert s.meta["voxels"] == int((labels == s.meta["label"]).sum())
        assert -0.05 < s.volume / s.meta["voxels"] - 1.0 < -0.01
        # the level set is the signed distance of that mesh: phi at the centre ~ -radius
        ls = s.levelset
        ijk = np.round((np.array(c, float) - ls.origin) / ls.spacing).astype(int)
        assert ls.values[tuple(ijk)] == pytest.approx(-rad, abs=0.6)
    # without border dropping the cut sphere is kept too
    shapes_all, rep_all = labels_to_shapes(labels, drop_border=False, min_voxels=50)
    assert rep_all["kept"] == len(INTERIOR) + len(BORDER)


def test_labelled_source_npy_npz_tif(tmp_path):
    labels = sphere_labels(INTERIOR + BORDER)
    np.save(tmp_path / "lab.npy", labels)
    np.savez(tmp_path / "lab.npz", labels=labels, other=np.zeros(3))
    tifffile.imwrite(tmp_path / "lab.tif", labels.astype(np.uint16))
    for name, kw in [("lab.npy", {}), ("lab.npz", {"key": "labels"}), ("lab.tif", {})]:
        pop = LabelledVolumeSource(path=str(tmp_path / name), voxel_size=2.0, length_unit="um", **kw).load()
        assert pop.report["kept"] == len(INTERIOR) and pop.report["dropped_border"] == 1
        vols = sorted(s.volume for s in pop)
        expect = sorted(8.0 * (labels == i + 1).sum() for i in range(len(INTERIOR)))  # 2³ per voxel
        np.testing.assert_allclose(vols, expect, rtol=0.05)  # smoothing shaves 2-4 %, see above
    with pytest.raises(InputError, match="lab.npz.*key="):
        LabelledVolumeSource(path=str(tmp_path / "lab.npz")).load()
    np.save(tmp_path / "flat.npy", labels[0])
    with pytest.raises(InputError, match="flat.npy.*3-D"):
        LabelledVolumeSource(path=str(tmp_path / "flat.npy")).load()
    np.save(tmp_path / "float.npy", labels + 0.5)
    with pytest.raises(InputError, match="float.npy.*non-integer"):
        LabelledVolumeSource(path=str(tmp_path / "float.npy")).load()


def test_xrct_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="nope.tif: no such file"):
        XRCTSource(path=str(tmp_path / "nope.tif")).load()
    tifffile.imwrite(tmp_path / "flat.tif", np.zeros((20, 20), np.uint16))
    with pytest.raises(InputError, match="flat.tif: expected a 3-D volume"):
        XRCTSource(path=str(tmp_path / "flat.tif")).load()
    tifffile.imwrite(tmp_path / "const.tif", np.full((20, 20, 20), 7, np.uint16))
    with pytest.raises(InputError, match="const.tif: volume is constant"):
        XRCTSource(path=str(tmp_path / "const.tif")).load()
    # one blob filling the volume's faces: only border grains -> no whole grains
    grey = np.zeros((20, 20, 20), np.uint16)
    grey[:, :10] = 1000
    tifffile.imwrite(tmp_path / "cut.tif", grey)
    with pytest.raises(InputError, match="cut.tif: segmentation check largest_fraction = 1 .*parents.threshold"):
        XRCTSource(path=str(tmp_path / "cut.tif")).load()
    with pytest.raises(InputError, match="cut.tif: no whole grains found"):
        XRCTSource(path=str(tmp_path / "cut.tif"), checks={"refuse": False}).load()
    with pytest.raises(ConfigError, match="min_distance"):
        XRCTSource(min_distance=0)


def test_xrct_folder_of_slices(tmp_path, synthetic_ct):
    grey = tifffile.imread(synthetic_ct)
    folder = tmp_path / "slices"
    folder.mkdir()
    for i, sl in enumerate(grey):
        tifffile.imwrite(folder / f"slice_{i:03d}.tif", sl)
    pop = XRCTSource(path=str(folder)).load()
    assert pop.report["kept"] == len(INTERIOR) and pop.report["volume_shape"] == list(SHAPE)


def test_mesh_folder_round_trip(tmp_path):
    prims = {
        "box.stl": trimesh.creation.box(extents=(2.0, 3.0, 4.0)),
        "ball.ply": trimesh.creation.icosphere(subdivisions=3, radius=1.5),
        "can.obj": trimesh.creation.cylinder(radius=1.0, height=2.0, sections=48),
    }
    for name, m in prims.items():
        m.export(tmp_path / name)
    (tmp_path / "notes.txt").write_text("not a mesh")
    pop = MeshFolderSource(path=str(tmp_path), length_unit="mm").load()
    assert [s.meta["id"] for s in pop] == ["ball", "box", "can"]
    got = {s.meta["id"]: s.volume for s in pop}
    assert got["box"] == pytest.approx(24.0, rel=1e-9)
    assert got["ball"] == pytest.approx(prims["ball.ply"].volume, rel=1e-6)
    assert got["can"] == pytest.approx(prims["can.obj"].volume, rel=1e-6)
    # the cylinder's polygonal volume is within 0.3 % of pi r^2 h (48 sections)
    assert got["can"] == pytest.approx(np.pi * 2.0, rel=3e-3)
    assert MeshFolderSource(path=str(tmp_path), pattern="*.stl", scale=2.0).load().shapes[0].volume == pytest.approx(8 * 24.0)


def test_mesh_folder_broken_file(tmp_path):
    trimesh.creation.box().export(tmp_path / "good.stl")
    open_box = trimesh.creation.box()
    open_box.update_faces(np.arange(len(open_box.faces)) != 0)  # one triangle missing: not closed
    open_box.export(tmp_path / "holey.stl")
    with pytest.raises(ShapeError, match="holey.stl.*not watertight"):
        MeshFolderSource(path=str(tmp_path)).load()
    pop = MeshFolderSource(path=str(tmp_path), skip_invalid=True).load()
    assert pop.report["kept"] == 1 and pop.report["dropped_invalid"] == 1
    assert "holey.stl" in next(iter(pop.report["invalid"]))
    # repair closes the missing triangle: the unit box is whole again
    rep = MeshFolderSource(path=str(tmp_path), repair=True).load()
    assert rep.report["kept"] == 2 and len(rep.report["repaired"]) == 1
    assert all(s.volume == pytest.approx(1.0, rel=1e-6) for s in rep)
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat garbage\n")
    with pytest.raises(InputError, match="junk.ply"):
        MeshFolderSource(path=str(tmp_path), repair=True).load()
    with pytest.raises(InputError, match="no such folder"):
        MeshFolderSource(path=str(tmp_path / "missing")).load()


def test_store_round_trip(tmp_path):
    from shapeclone.io.store import StoreWriter

    labels = sphere_labels(INTERIOR)
    shapes, _ = labels_to_shapes(labels, voxel_size=1.0, id_prefix="s")
    path = tmp_path / "parents.h5"
    with StoreWriter(path, length_unit="mm") as w:
        for s in shapes:
            w.append(s)
    pop = StoreSource(path=str(path)).load()
    assert len(pop) == len(shapes) and pop.length_unit == "mm"
    for a, b in zip(shapes, pop):
        assert b.meta["id"] == a.meta["id"] and b.meta["label"] == a.meta["label"]
        assert b.volume == pytest.approx(a.volume, rel=1e-9)
        np.testing.assert_array_equal(b.levelset.values, a.levelset.values)
    assert len(StoreSource(path=str(path), limit=2).load()) == 2
    # a writer killed before close() leaves only its committed shards: they are read back
    killed = tmp_path / "killed.h5"
    w = StoreWriter(killed)
    for s in shapes[:3]:
        w.append(s)
    pop = StoreSource(path=str(killed)).load()
    assert [s.meta["id"] for s in pop] == [s.meta["id"] for s in shapes[:3]]
    with pytest.raises(InputError, match="missing.h5"):
        StoreSource(path=str(tmp_path / "missing.h5")).load()


# -- the real scan --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def snow():
    return XRCTSource().load()


@pytest.mark.slow
def test_real_scan_counts(snow):
    r = snow.report
    # Measured once on the bundled 100³ snow.tif with the default parameters (grey sigma 1, Otsu,
    # extended-maxima markers h 0.9 on the 0.5-smoothed distance map): 277 watershed labels, 188
    # touching a face (a 100-voxel field of view cut by grains ~16 voxels across: about 2/3 of the
    # labels reach a face), none debris, none invalid -> 89 whole grains. Over h 0.75-0.95 the
    # count goes 99 -> 84 with the largest grain unchanged (24.4 voxels across); h 1.0 starts
    # merging real pairs (largest 25.5) and h 0.5 cuts grains (23 cuts with neck ratio > 0.8).
    assert r["labels_found"] == 277
    assert r["dropped_border"] == 188
    assert r["dropped_small"] == 0 and r["dropped_invalid"] == 0
    assert r["kept"] == 89 == len(snow)
    assert r["threshold"] == pytest.approx(23394.1, abs=1.0)  # between the pore (11.5k) and grain (32.8k) peaks
    # no watershed cut is nearly as thick as the grain it splits (the over-segmentation symptom;
    # with peak_local_max markers min_distance 6 there were 49 such cuts over 0.8)
    assert r["necks"]["ratio_over_0.8"] == 0
    # the segmentation's self-checks, measured on it: far inside every limit (docs/segmentation.md)
    seg = r["segmentation"]
    assert seg["grains"] == 277 and seg["failed_checks"] == [] and seg["centroid_outside"] == []
    assert seg["largest_fraction"] == pytest.approx(0.0134, abs=5e-4)  # 7683 of 575 k solid voxels
    assert seg["largest_to_median"] == pytest.approx(4.13, abs=0.01)  # 7683 / 1860 voxels
    assert seg["unresolved_fraction"] == 0.0 and seg["border_fraction"] == pytest.approx(188 / 277)
    assert abs(seg["radial_trend"]) < 0.02  # solid grey flat from axis to rim (+1.0 % of the contrast)


@pytest.mark.slow
def test_real_scan_grain_sizes(snow):
    d = equivalent_diameter([s.meta["voxels"] for s in snow])
    # whole grains are 8-24 voxels across (slices checked by eye); measured mean 16.1, min 8.2, max 24.4
    assert 15.0 < d.mean() < 17.0
    assert d.min() > 7.5 and d.max() < 25.0
    # surface smoothing (sigma 0.7 voxel) shaves convex corners: mesh volume / voxel count was
    # measured between 0.87 (smallest, roughest grains) and 0.98, median 0.96
    ratio = np.array([s.volume / s.meta["voxels"] for s in snow])
    assert 0.84 < ratio.min() and ratio.max() < 1.0 and 0.93 < np.median(ratio) < 0.98
    # every grain is one closed surface (label 132 has a narrow pocket that the surface smoothing
    # sealed into a 0.7-voxel³ bubble before mask_to_mesh filled such bubbles)
    assert all(s.mesh.body_count == 1 for s in snow)
    for s in snow.shapes[:5]:
        assert s.mesh.is_watertight and s.levelset.spacing == 1.0
        assert np.median(s.levelset.gradient_norm_near_surface()) == pytest.approx(1.0, abs=0.05)
