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


def critical_state(
    axial_strain: np.ndarray, friction_deg: np.ndarray, volumetric_strain: np.ndarray, window_strain: float
) -> dict:
    """Critical-state friction angle: the mean mobilised angle over the last ``window_strain`` of
    axial strain, with the mean dilatancy rate dε_v/dε_a there (≈ 0 at a critical state; a
    least-squares slope) and the window's start."""
    eps = np.asarray(axial_strain, float)
    last = eps >= eps[-1] - window_strain
    if last.sum() < 2:
        last[-2:] = True
    slope = float(np.polyfit(eps[last], np.asarray(volumetric_strain, float)[last], 1)[0])
    return {
        "critical_friction_angle_deg": float(np.nanmean(np.asarray(friction_deg, float)[last])),
        "critical_dilatancy_rate": slope,
        "critical_window_from_strain": float(eps[last][0]),
    }


def dilatancy_angle(axial_strain: np.ndarray, volumetric_strain: np.ndarray, at_strain: float, window_strain: float) -> dict:
    """Dilatancy angle at ``at_strain`` from the least-squares slope s = dε_v/dε_a over ±window/2
    (compression positive, so dilation has s < 0): sin ψ = -s / (2 - s) (triaxial compression)."""
    eps, ev = np.asarray(axial_strain, float), np.asarray(volumetric_strain, float)
    near = np.abs(eps - at_strain) <= 0.5 * window_strain
    if near.sum() < 2:
        k = int(np.argmin(np.abs(eps - at_strain)))
        near = np.zeros(len(eps), bool)
        near[max(0, k - 1) : k + 2] = True
    s = float(np.polyfit(eps[near], ev[near], 1)[0])
    return {"dilatancy_angle_deg": float(np.degrees(np.arcsin(np.clip(-s / (2.0 - s), -1.0, 1.0)))), "dilatancy_rate_at_peak": s}


def secant_modulus_50(axial_strain: np.ndarray, deviator: np.ndarray) -> dict[str, float]:
    """E50, the secant modulus from the start of shearing to half the peak deviator stress:
    E50 = (q50 - q0) / (ε50 - ε0) with q50 = q0 + (q_peak - q0)/2 and ε50 where the deviator
    first reaches it (linear interpolation between samples)."""
    eps, q = np.asarray(axial_strain, float), np.asarray(deviator, float)
    rise = q - q[0]
    half = 0.5 * float(np.nanmax(rise))
    if not half > 0 or len(eps) < 2:
        return {"e50_Pa": float("nan"), "axial_strain_at_e50": float("nan")}
    k = int(np.argmax(rise >= half))  # first sample at or past half the peak (k >= 1 since rise[0] = 0 < half)
    frac = (half - rise[k - 1]) / (rise[k] - rise[k - 1])
    eps50 = float(eps[k - 1] + frac * (eps[k] - eps[k - 1]))
    return {"e50_Pa": half / (eps50 - eps[0]), "axial_strain_at_e50": eps50}


def mohr_coulomb_envelope(sigma3: np.ndarray, sigma1: np.ndarray) -> dict[str, float]:
    """The Mohr-Coulomb envelope τ = c + σ tan φ touching the Mohr circles of failure states
    (σ3, σ1): a least-squares line t = c cos φ + s sin φ through their tops (s = (σ1 + σ3)/2,
    t = (σ1 - σ3)/2), and the cohesionless fit (c = 0) through the origin beside it; with the
    line's RMS residual in t. Needs two distinct confining stresses for c."""
    s3, s1 = np.asarray(sigma3, float), np.asarray(sigma1, float)
    ok = np.isfinite(s3) & np.isfinite(s1)
    s, t = 0.5 * (s1[ok] + s3[ok]), 0.5 * (s1[ok] - s3[ok])
    out = {
        "friction_angle_c0_deg": float(np.degrees(np.arcsin(np.clip(np.dot(s, t) / np.dot(s, s), -1, 1))))
        if len(s)
        else float("nan"),
        "friction_angle_deg": float("nan"),
        "cohesion_Pa": float("nan"),
        "rms_residual_Pa": float("nan"),
        "states": float(len(s)),
    }
    if len(np.unique(s3[ok])) >= 2:
        slope, intercept = np.polyfit(s, t, 1)
        phi = float(np.arcsin(np.clip(slope, -1.0, 1.0)))
        out.update(
            friction_angle_deg=float(np.degrees(phi)),
            cohesion_Pa=float(intercept / np.cos(phi)),
            rms_residual_Pa=float(np.sqrt(np.mean((t - (intercept + slope * s)) ** 2))),
        )
    return out
