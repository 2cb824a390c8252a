"""Random spherical-harmonic particles: star-shaped, smooth grains with a prescribed spectrum.

r(theta, phi) = r0 * (1 + sum_{l=2..L} sum_{m=-l..l} a_lm Y_lm(theta, phi)), with real
orthonormal harmonics Y_lm and independent coefficients a_lm ~ N(0, sigma_l²), where
sigma_l = amplitude * (l / 2) ** (-beta) (a power-law spectrum as measured on sand grains by
spherical-harmonic analysis, e.g. Wei et al. 2018, Zhou et al. 2015; beta ~ 1.5-2.5). l = 0 is the
size, l = 1 only shifts the centre and is left out. The surface is an icosphere (not the embryo's
spherical mesh) displaced radially, then stretched by per-grain axis ratios (elongation,
flatness) drawn from Beta distributions and scaled to a log-normal equivalent diameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.special import sph_harm_y

from shapeclone.population import Population
from shapeclone.shape import Shape


def real_harmonics(l_max: int, theta: np.ndarray, phi: np.ndarray, l_min: int = 2) -> np.ndarray:
    """(n_points, n_terms) real orthonormal spherical harmonics Y_lm, l_min <= l <= l_max
    (scipy.special.sph_harm_y; theta polar, phi azimuth)."""
    cols = []
    for l in range(l_min, l_max + 1):
        for m in range(-l, l + 1):
            Y = sph_harm_y(l, abs(m), theta, phi)
            if m < 0:
                cols.append(np.sqrt(2) * (-1) ** m * Y.imag)
            elif m == 0:
                cols.append(Y.real)
            else:
                cols.append(np.sqrt(2) * (-1) ** m * Y.real)
    return np.column_stack(cols)


def harmonic_radius(
    basis: np.ndarray, l_of_term: np.ndarray, rng: np.random.Generator, amplitude: float, beta: float
) -> np.ndarray:
    """Relative radius 1 + sum a_lm Y_lm at the basis points, floored at 0.3 (keeps a star shape)."""
    sigma = amplitude * (l_of_term / 2.0) ** (-beta)
    a = rng.standard_normal(len(sigma)) * sigma
    return np.maximum(1.0 + basis @ a, 0.3)


@dataclass
class SphericalHarmonicParticles:
    """A generator of synthetic parents (not a registered plugin: a test/benchmark fixture)."""

    l_max: int = 12
    amplitude: float = 0.12
    beta: float = 2.0
    subdivisions: int = 3
    diameter_median: float = 20.0
    diameter_log_sd: float = 0.15
    elongation_beta: tuple[float, float] = (8.0, 2.5)  # b/a ~ Beta: mean ~0.76
    flatness_beta: tuple[float, float] = (8.0, 2.5)  # c/b

    def __post_init__(self) -> None:
        self.sphere_ = trimesh.creation.icosphere(subdivisions=self.subdivisions)
        d = np.asarray(self.sphere_.vertices)
        theta = np.arccos(np.clip(d[:, 2], -1, 1))
        phi = np.arctan2(d[:, 1], d[:, 0])
        self.basis_ = real_harmonics(self.l_max, theta, phi)
        self.l_of_term_ = np.concatenate([[l] * (2 * l + 1) for l in range(2, self.l_max + 1)]).astype(float)

    def shape(self, rng: np.random.Generator) -> Shape:
        d = np.asarray(self.sphere_.vertices)
        r = harmonic_radius(self.basis_, self.l_of_term_, rng, self.amplitude, self.beta)
        v = d * r[:, None]
        e = rng.beta(*self.elongation_beta)
        f = rng.beta(*self.flatness_beta)
        v = v * np.array([1.0, e, e * f])
        v = v @ _random_rotation(rng).T
        mesh = trimesh.Trimesh(v, self.sphere_.faces, process=False)
        D = self.diameter_median * np.exp(self.diameter_log_sd * rng.standard_normal())
        scale = D / (6.0 * mesh.volume / np.pi) ** (1.0 / 3.0)
        mesh = trimesh.Trimesh((v - mesh.center_mass) * scale, self.sphere_.faces, process=False)
        return Shape(mesh=mesh, meta={"source": "synthetic:spherical_harmonics"}, validate=False)

    def population(self, n: int, rng: np.random.Generator) -> Population:
        shapes = []
        for i in range(n):
            shapes.append(self.shape(rng).with_meta(id=f"sh-{i:05d}"))
        return Population(shapes=shapes, name="synthetic_harmonics", report={"generator": repr(self)})


def random_harmonic_shape(rng: np.random.Generator, **kw) -> Shape:
    return SphericalHarmonicParticles(**kw).shape(rng)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=rng).as_matrix()
