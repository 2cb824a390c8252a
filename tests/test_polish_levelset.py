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
    assert res.shape.volume == pytest.approx(s.volume, rel=1e-3) and res.shape.mesh.euler_number == 0
    assert measured_roundness(res.shape) == pytest.approx(res.measured["roundness"])


def test_a_clone_rounder_than_its_target_is_returned_unreached():
    s = box_with_hole()
    res = LevelSetSmoothingPolisher().polish(s, {"roundness": 0.01}, np.random.default_rng(0))
    assert res.shape is s and not res.reached and "cannot sharpen" in res.message
    assert LevelSetSmoothingPolisher().polish(s, {}, np.random.default_rng(0)).message.startswith("no 'roundness' target")
