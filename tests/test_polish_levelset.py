"""The levelset_smoothing polisher: rounds a clone of any topology towards its roundness target."""

import numpy as np
import pytest

from grains.polish.laplacian import measured_roundness
from grains.polish.levelset import LevelSetSmoothingPolisher, smoothed_surface
from shapeclone.geometry.levelset import LevelSet
from shapeclone.shape import Shape


def box_with_hole(n=36):
    """A 3 x 2 x 1.2 box with sharp edges and a square hole through it: not star-shaped, genus 1."""
    u = np.linspace(-2.0, 2.0, n)
    X, Y, Z = np.meshgrid(u, u, u, indexing="ij")
    box = np.maximum.reduce([np.abs(X) - 1.5, np.abs(Y) - 1.0, np.abs(Z) - 0.6])
    hole = np.maximum(np.abs(X) - 0.4, np.abs(Y) - 0.4)
    phi = np.maximum(box, -hole)
    ls = Shape(levelset=LevelSet(phi, np.full(3, u[0]), u[1] - u[0]))
    return Shape(mesh=ls.mesh, levelset_resolution=n, levelset_padding=2)


def test_smoothing_keeps_volume_and_the_hole():
    s = box_with_hole()
    ls = s.levelset
    mesh = smoothed_surface(ls.values, ls.origin, ls.spacing, 2.0, s.volume)
    assert abs(mesh.volume) == pytest.approx(s.volume, rel=1e-6) and mesh.euler_number == 0


def test_a_target_between_raw_and_widest_smoothing_is_reached():
    s = box_with_hole()
    pol = LevelSetSmoothingPolisher(max_sigma=2.5, tolerance=0.005)
    r0 = measured_roundness(s)
    ls = s.levelset
    r_max = measured_roundness(
        Shape(mesh=smoothed_surface(ls.values, ls.origin, ls.spacing, 2.5, s.volume), levelset_resolution=36)
    )
    assert r_max > r0 + 0.05  # smoothing rounds the sharp edges
    target = 0.5 * (r0 + r_max)
    res = pol.polish(s, {"roundness": target}, np.random.default_rng(0))
    assert res.reached and abs(res.measured["roundness"] - target) <= 0.005 and res.gap <= 0.005
    # the extents are kept; the volume, restored before the stretch, moves by what smoothing pulled in
    assert np.allclose(np.ptp(res.shape.mesh.vertices, axis=0), np.ptp(s.mesh.vertices, axis=0), rtol=1e-9)
    assert res.shape.volume == pytest.approx(s.volume, rel=0.1) and res.shape.mesh.euler_number == 0
    assert measured_roundness(res.shape) == pytest.approx(res.measured["roundness"])


def bumpy_ellipsoid(n=40):
    """A 3 x 2 x 1.6 ellipsoid with fine bumps: relief that smoothing removes and the detail gain scales."""
    u = np.linspace(-2.0, 2.0, n)
    X, Y, Z = np.meshgrid(u, u, u, indexing="ij")
    phi = 0.9 * (np.sqrt((X / 1.5) ** 2 + Y**2 + (Z / 0.8) ** 2) - 1.0) + 0.06 * np.sin(6 * X) * np.sin(6 * Y) * np.sin(6 * Z)
    ls = Shape(levelset=LevelSet(phi, np.full(3, u[0]), u[1] - u[0]))
    return Shape(mesh=ls.mesh, levelset_resolution=n, levelset_padding=2)


def test_the_detail_gain_holds_the_target_volume_surface_ratio():
    """Smoothing alone raises V/A; with a V/A target the polished surface meets both targets (a
    target a fifth of the way to the widest smoothing: the detail left at that sigma can carry it)."""
    s = bumpy_ellipsoid()
    ls = s.levelset
    r0 = measured_roundness(s)
    r_max = measured_roundness(
        Shape(mesh=smoothed_surface(ls.values, ls.origin, ls.spacing, 2.5, s.volume), levelset_resolution=40)
    )
    target = {"roundness": r0 + 0.2 * (r_max - r0), "volume_surface_ratio": s.volume / s.area}
    plain = LevelSetSmoothingPolisher(max_sigma=2.5, match_volume_surface=False).polish(s, target, np.random.default_rng(0))
    res = LevelSetSmoothingPolisher(max_sigma=2.5).polish(s, target, np.random.default_rng(0))
    va = lambda shape: shape.volume / shape.area / target["volume_surface_ratio"] - 1.0  # noqa: E731
    assert plain.reached and va(plain.shape) > 0.005  # smoothing alone raised V/A
    assert res.reached and abs(va(res.shape)) <= 0.002 and res.shape.mesh.is_watertight
    assert np.allclose(np.ptp(res.shape.mesh.vertices, axis=0), np.ptp(s.mesh.vertices, axis=0), rtol=1e-9)


def test_a_clone_rounder_than_its_target_is_returned_unreached():
    s = box_with_hole()
    res = LevelSetSmoothingPolisher().polish(s, {"roundness": 0.01}, np.random.default_rng(0))
    res = LevelSetSmoothingPolisher().polish(
        s, {"roundness": 0.01, "volume_surface_ratio": s.volume / s.area}, np.random.default_rng(0)
    )
    assert res.shape is s and not res.reached and "cannot sharpen" in res.message  # its V/A met already: kept as it is
    assert LevelSetSmoothingPolisher().polish(s, {}, np.random.default_rng(0)).message.startswith("no 'roundness' target")


def test_a_clone_rounder_than_its_target_takes_a_sharper_sibling():
    from grains.embryo.sdf_modes import BandedShape

    sharp = box_with_hole()
    ls = sharp.levelset
    round_ = BandedShape(mesh=smoothed_surface(ls.values, ls.origin, ls.spacing, 2.5, sharp.volume), levelset_resolution=36)
    sharp_b = BandedShape(mesh=sharp.mesh, levelset_resolution=36)
    target = measured_roundness(sharp_b)
    assert measured_roundness(round_) > target + 0.05
    clone = round_.with_siblings([lambda: round_, lambda: sharp_b])
    res = LevelSetSmoothingPolisher(match_volume_surface=False).polish(clone, {"roundness": target}, np.random.default_rng(0))
    assert res.reached and res.shape is sharp_b and res.iterations == 3  # the raw clone and two siblings measured
    res = LevelSetSmoothingPolisher(sharper_siblings=1, match_volume_surface=False).polish(
        clone, {"roundness": target}, np.random.default_rng(0)
    )
    assert not res.reached and "cannot sharpen" in res.message and res.shape.siblings == ()
