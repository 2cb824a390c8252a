"""Soil-mechanics figures from triaxial time series and stress tensors (plain functions).

Confidence intervals over repeated runs (mean_ci, difference_ci) are the core's
(:mod:`shapeclone.mechanics`); this module holds only what is specific to a triaxial test."""

from __future__ import annotations

import numpy as np


def mobilised_friction_angle(sigma1: np.ndarray, sigma3: np.ndarray) -> np.ndarray:
    """asin((σ1 - σ3)/(σ1 + σ3)) in degrees (compression positive)."""
    s1, s3 = np.asarray(sigma1, float), np.asarray(sigma3, float)
    return np.degrees(np.arcsin(np.clip((s1 - s3) / (s1 + s3), -1.0, 1.0)))


def stress_invariants(sigma: np.ndarray) -> dict[str, float]:
    """Mean stress p = tr(σ)/3, deviator s = σ - p·1 and J2 = s:s/2 of a 3x3 stress tensor."""
    sigma = np.asarray(sigma, float)
    p = float(np.trace(sigma) / 3.0)
    s = sigma - p * np.eye(3)
    return {"p": p, "J2": float(0.5 * np.sum(s * s)), "q": float(np.sqrt(3.0 * 0.5 * np.sum(s * s)))}


def peak(axial_strain: np.ndarray, friction_deg: np.ndarray, sigma1: np.ndarray, window_strain: float = 0.0) -> dict[str, float]:
    """Peak mobilised friction angle, the axial strain at the peak and σ1 at the peak (thesis
    Table 10). With ``window_strain`` > 0 the series are first smoothed by a centred moving
    average over that much axial strain (scipy's uniform_filter1d), so one flickering sample
    cannot be the peak; the raw maximum is returned too."""
    from scipy.ndimage import uniform_filter1d

    eps = np.asarray(axial_strain, float)
    phi = np.asarray(friction_deg, float)
    s1 = np.asarray(sigma1, float)
    raw = float(np.nanmax(phi))
    if window_strain > 0 and len(eps) > 2:
        step = float(np.median(np.diff(eps))) or window_strain
        width = max(1, int(round(window_strain / step)))
        phi = uniform_filter1d(phi, width, mode="nearest")
        s1 = uniform_filter1d(s1, width, mode="nearest")
    k = int(np.nanargmax(phi))
    return {
        "peak_friction_angle_deg": float(phi[k]),
        "axial_strain_at_peak": float(eps[k]),
        "sigma1_at_peak_Pa": float(s1[k]),
        "peak_friction_angle_raw_deg": raw,
    }


def inertial_number(strain_rate: float, diameter: float, density: float, pressure: float) -> float:
    """I = ε̇ d sqrt(ρ / p): quasi-static below ~1e-3."""
    return float(strain_rate * diameter * np.sqrt(density / pressure))
