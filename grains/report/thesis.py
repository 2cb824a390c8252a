"""The published GSC 2.0 figures (thesis section 4, Tables 4 and 5), shown beside ours.

Thesis: 2400 clones vs 2400 parents (regolith simulant). Errors are magnitudes in percent of the
parents' value. "grain diameter" is matched to our ``equivalent_diameter`` (the thesis's
"spherical radius"-based diameter) and "volume-surface ratio" to ``volume_surface_ratio``.
"""

from __future__ import annotations

#: shapeclone DNA column -> (thesis name, mean error %, std error %)  [Tables 4 and 5, GSC 2.0]
THESIS_ERRORS: dict[str, tuple[str, float, float]] = {
    "aspect_ratio": ("aspect ratio", 5.64, 10.17),
    "roundness": ("roundness", 5.16, 13.35),
    "equivalent_diameter": ("grain diameter", 10.41, 38.69),
    "volume_surface_ratio": ("volume-surface ratio", 2.42, 30.12),
}

#: thesis gradation (Fig. 12, by count): parents and clones Cu, Cc and the errors it reports (%)
THESIS_GRADATION = {
    "parents": {"Cu": 1.26, "Cc": 0.76},
    "clones": {"Cu": 1.15, "Cc": 0.79},
    "error_pct": {"Cu": 8.29, "Cc": 4.28},
}

THESIS_SAMPLE_SIZES = {"parents": 2400, "clones": 2400}

#: thesis §5 (LS-DEM, 1000 grains each, one packing, 20 % axial strain): Table 10's peak and Table 8's
#: porosity after isotropic compression; stresses in the thesis's own units (F/L², 5.1 confining)
THESIS_TRIAXIAL = {
    "parents": {
        "peak_friction_angle_deg": 35.36,
        "axial_strain_at_peak": 0.0290,
        "sigma1_at_peak": 13.28,
        "hydro_porosity": 0.327,
    },
    "clones": {
        "peak_friction_angle_deg": 31.05,
        "axial_strain_at_peak": 0.0645,
        "sigma1_at_peak": 14.81,
        "hydro_porosity": 0.334,
    },
    "error_pct": {
        "peak_friction_angle_deg": 12.11,
        "axial_strain_at_peak": 122.41,
        "sigma1_at_peak": 11.52,
        "hydro_porosity": 2.14,
    },
}
