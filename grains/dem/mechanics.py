"""Soil-mechanics figures from triaxial time series and stress tensors (plain functions)."""
from __future__ import annotations

import numpy as np
from scipy import stats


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


def peak(axial_strain: np.ndarray, friction_deg: np.ndarray, sigma1: np.ndarray) -> dict[str, float]:
    """Peak mobilised friction angle, the axial strain at the peak and σ1 at the peak (thesis
    Table 10)."""
    phi = np.asarray(friction_deg, float)
    k = int(np.nanargmax(phi))
    return {"peak_friction_angle_deg": float(phi[k]), "axial_strain_at_peak": float(np.asarray(axial_strain)[k]),
            "sigma1_at_peak_Pa": float(np.asarray(sigma1)[k])}


def inertial_number(strain_rate: float, diameter: float, density: float, pressure: float) -> float:
    """I = ε̇ d sqrt(ρ / p): quasi-static below ~1e-3."""
    return float(strain_rate * diameter * np.sqrt(density / pressure))


def mean_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and the Student-t confidence interval (low, high) of the mean."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    m = float(v.mean()) if len(v) else float("nan")
    if len(v) < 2:
        return m, float("nan"), float("nan")
    lo, hi = stats.t.interval(level, len(v) - 1, loc=m, scale=stats.sem(v))
    return m, float(lo), float(hi)


def difference_ci(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Difference of means b - a with Welch's confidence interval (scipy's ttest_ind)."""
    a = np.asarray(a, float)[np.isfinite(a)]
    b = np.asarray(b, float)[np.isfinite(b)]
    d = float(b.mean() - a.mean()) if len(a) and len(b) else float("nan")
    if len(a) < 2 or len(b) < 2:
        return d, float("nan"), float("nan")
    ci = stats.ttest_ind(b, a, equal_var=False).confidence_interval(level)
    return d, float(ci.low), float(ci.high)
