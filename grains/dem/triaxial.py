"""The `yade_triaxial` simulator: a drained triaxial test of a population on Yade (thesis §5)."""

from __future__ import annotations

import json
import logging
import tempfile
import time
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from shapeclone.errors import SimulationError
from shapeclone.interfaces import Params, SimulationResult, Simulator

from . import mechanics
from .clumps import clump_from_levelset, fit_clump
from .packing import check_no_overlap, draw_grains, jittered_lattice, random_rotations, random_sequential_packing
from .yade_run import check_log, run_yade_scene

log = logging.getLogger(__name__)

LADDER = ("spheres", "clumps", "levelset")
#: every grain model: the ladder, plus the five inscribed spheres inflated to the grain's volume (for comparison)
FIDELITIES = LADDER + ("clumps_inflated",)


# Level-set grains need their own compaction, lateral control and sigma3 check (measured on 125
# snow grains, 200 surface nodes, docs/dem.md): frictionless compaction overlaps them by > 10 % of
# a diameter (Yade's level-set contact uses one deepest node per pair), so they compact at
# friction_deg; the side walls use a gentler integral (gain 0.1, rate 0.2: measured to complete).
# While shearing, a contact now and then sinks deep between the sparse surface nodes (to ~0.2 d,
# storing ~1e3 x a normal contact's energy) and lets go: the grains fly at 10-20 m/s, every side
# wall sees 2-4x the pressure for ~50-400 steps, then the servo recovers (traced per servo call;
# not wind-up: the integral term was steady before each burst). A single recorded sample then
# misses sigma3 by up to 114 %, while its mean over the 0.5 % strain window the peak is taken on
# stayed within 5-22.5 % (five complete runs); so the level-set guard tests that trailing window
# (25 %: a thin margin, a large burst can still stop a run), the samples' maximum is still reported. The contact lets grains interpenetrate by about the surface-node
# spacing (~0.12 d at 200 nodes): the level-set overlap guard is 15 %.
LEVELSET_DEFAULTS = {
    "compaction_friction_deg": None,
    "servo_integral_gain": 0.1,
    "servo_integral_rate_limit": 0.2,
    "sigma3_tolerance": 0.25,
    "sigma3_check_window_strain": 0.005,
    "max_overlap_fraction": 0.15,
}


class YadeTriaxial(Simulator):
    """Drained triaxial compression of N grains on Yade (``yade -j1 -n -x``), thesis §5.

    1. Draw ``n_grains`` grains from the population (parents with replacement in uniformly random
       orientations when there are fewer), scale them to metres (``length_scale`` or a mean
       volume-equivalent diameter ``mean_diameter_m``).
    2. Pack them without overlaps: random sequential addition of the circumscribed spheres
       (×(1+``packing_gap``)) at ``packing_solid_fraction`` in a box of height/width
       ``sample_aspect`` (or ``packing='lattice'``: a jittered cubic lattice of the largest
       circumscribed diameter); checked before Yade and again after Yade's first step.
    3. Loose compaction: the gas of grains and the walls are compressed affinely (each body at
       -rate·(x - centre), the z walls at ``loose_wall_speed``·sqrt(p/ρ)) until the grains touch.
       Hydrostatic compression by six servo-controlled plane ``Wall``s (gravity free) to
       ``confining_pressure_Pa``: frictionless (``compaction_friction_deg``) until the pressure is
       near and the porosity plateaus, then with friction on until the pressure is within
       ``pressure_tol``, the porosity has plateaued and, for spheres/clumps, the unbalanced force
       is quiet (level-set scenes never get quiet, see docs/dem.md).
    4. Triaxial compression: the z walls close at a constant rate ε̇ = I/(d·sqrt(ρ/p)) from the
       target ``inertial_number`` I, the lateral walls hold σ3, up to ``max_axial_strain``.
    5. Linear contact law (Cundall-Strack): kn = ``young_modulus_Pa``·d_mean, ks = ``shear_ratio``·kn,
       Coulomb friction ``friction_deg``; dt = ``timestep_safety`` x the stable step of the contact
       stiffness, rotations included (grains.dem.health), recomputed at every health check.

    Grains are modelled at ``fidelity``: equivalent-volume spheres; multi-sphere clumps fitted to
    each grain's level set to coverage and surface-distance targets (grains.dem.clumps.fit_clump),
    mass set to the grain's; Yade LevelSet bodies with ``surface_nodes`` boundary nodes; or
    ``auto``: climb that ladder on a pilot scene until the peak friction angle changes by less
    than ``auto_tolerance_deg`` (``clumps_inflated``: five inscribed spheres inflated to the
    grain's volume, for comparison).

    Health checks every ``check_every`` steps or fewer (NaN, box inverted or grains outside the walls, overlap >
    ``max_overlap_fraction`` of a diameter, kinetic-energy blow-up) and of Yade's log raise
    :class:`SimulationError` with the phase, step and a saved state.
    """

    # TOST margins of the twin test, each worth about 1° of peak friction angle (docs/dem.md#the-equivalence-verdict):
    # ±1° on the angles; porosity ±0.008 (Bolton 1986: 1° of peak per ~0.008 of porosity for a sand at 100 kPa)
    equivalence_margins = {
        "peak_friction_angle_deg": 1.0,
        "critical_friction_angle_deg": 1.0,
        "dilatancy_angle_deg": 1.0,
        "hydro_porosity": 0.008,
    }
    # relative margins (a fraction of the first population's mean): σ1 at peak ±5 %, what 1° of peak
    # changes σ1 = σ3 (1 + sin φ)/(1 - sin φ) by at φ = 40-50°
    relative_equivalence_margins = {"sigma1_at_peak_Pa": 0.05}

    class Params(Params):
        n_grains: int = Field(1000, ge=2, description="grains in the sample (thesis: 1000)")
        fidelity: Literal["spheres", "clumps", "levelset", "clumps_inflated", "auto"] = Field(
            "clumps", description="grain model (docs/dem.md#fidelity-ladder-fidelity), or 'auto' to choose on a pilot scene"
        )
        length_scale: float | None = Field(
            None, gt=0, description="metres per population length unit; None: scale to mean_diameter_m"
        )
        mean_diameter_m: float = Field(1e-3, gt=0, description="mean volume-equivalent diameter [m] when length_scale is None")
        density: float = Field(2650.0, gt=0, description="grain density [kg/m^3] (quartz)")
        young_modulus_Pa: float = Field(
            1e8, gt=0, description="contact modulus: kn = E x mean diameter (kn/(p d) = 1000 at the defaults)"
        )
        shear_ratio: float = Field(0.7, ge=0, le=1, description="ks / kn")
        friction_deg: float = Field(30.0, ge=0, lt=90, description="inter-grain friction angle during triaxial compression [deg]")
        compaction_friction_deg: float | None = Field(
            0.0,
            ge=0,
            lt=90,
            description="friction during hydrostatic compression (0: frictionless, dense; None: friction_deg, loose)",
        )
        confining_pressure_Pa: float = Field(100e3, gt=0, description="hydrostatic and lateral confining pressure [Pa]")
        sample_aspect: float = Field(2.0, gt=0.2, le=5, description="initial sample height / width (thesis: 2.0-2.1)")
        boundary: Literal["walls", "periodic"] = Field(
            "walls",
            description="six servo-controlled walls, or a periodic cell (Yade's PeriTriaxController; spheres and clumps)",
        )
        packing: Literal["random", "lattice"] = Field(
            "random",
            description="initial placement: 'random' sequential addition or a jittered 'lattice' (docs/dem.md#how-a-run-goes)",
        )
        packing_solid_fraction: float = Field(
            0.3, gt=0, lt=0.5, description="'random' packing: the circumscribed spheres' volume fraction in the initial box"
        )
        packing_gap: float = Field(0.05, ge=0.0, le=2.0, description="lattice cell = largest circumscribed diameter * (1 + gap)")
        mixing_distance: float | None = Field(
            None,
            ge=0,
            le=20,
            description="gravity-free mixing before compaction, in mean diameters (None: 1 for the lattice, else 0)",
        )
        mixing_speed: float = Field(0.2, gt=0, le=1, description="mixing speed as a fraction of sqrt(p/rho)")
        damping: float = Field(0.2, ge=0, lt=1, description="Yade's local non-viscous damping")
        compaction_damping: float | None = Field(
            None,
            ge=0,
            lt=1,
            description="local damping before shearing (mixing, loose and hydrostatic compaction; None: damping)",
        )
        timestep_safety: float = Field(
            0.5,
            gt=0,
            le=50,
            description="time step / the stable step sqrt(2)·min sqrt(m/K) of the contacts, rotations included (docs/dem.md)",
        )
        mass_floor_fraction: float = Field(
            1.0,
            ge=0,
            le=1,
            description="grains lighter than this fraction of the mean grain mass are raised to it (0: off; docs/dem.md)",
        )
        inertial_number: float = Field(
            2.5e-3,
            gt=0,
            le=0.5,
            description="inertial number of the triaxial loading (mean diameter, true density; quasi-static: I << 1e-2)",
        )
        loose_wall_speed: float = Field(
            1.0,
            ge=0,
            le=2,
            description="loose compaction: z walls close at this fraction of sqrt(p/rho), grains moving affinely (0: off)",
        )
        loose_end_coordination: float = Field(
            1.0, gt=0, le=6, description="loose compaction ends at this many real interactions per grain"
        )
        compaction_inertial_number: float = Field(
            1e-2, gt=0, le=1, description="cap of the wall speed during hydrostatic compaction, as an inertial number"
        )
        max_axial_strain: float = Field(
            0.40,
            gt=0,
            le=0.6,
            description="axial strain at which the triaxial phase stops (thesis: 20 %; critical state: >= 40 %)",
        )
        critical_window_strain: float = Field(
            0.10, gt=0, le=0.5, description="the critical-state angle is the mean over this last stretch of axial strain"
        )
        dilatancy_window_strain: float = Field(
            0.01, gt=0, le=0.1, description="axial strain around the peak over which dε_v/dε_a is fitted for the dilatancy angle"
        )
        peak_window_strain: float = Field(
            0.005, ge=0, le=0.05, description="moving-average window (axial strain) before taking the peak; 0: raw maximum"
        )
        pressure_tol: float = Field(
            0.02, gt=0, le=0.5, description="relative tolerance on the mean wall pressure after hydrostatic compression"
        )
        compaction_plateau_tol: float = Field(
            1e-3, gt=0, description="porosity plateau that ends the frictionless compaction stage"
        )
        porosity_plateau_tol: float = Field(
            2e-4, gt=0, description="max porosity change over plateau_window checks for the plateau"
        )
        plateau_window: int = Field(5, ge=1, description="checks over which the porosity must plateau")
        unbalanced_force_tol: float = Field(
            0.02, gt=0, description="unbalanced force for a quiet sphere/clump packing (not used for level sets)"
        )
        max_hydrostatic_steps: int = Field(400_000, ge=100, description="step limit of the hydrostatic phase")
        servo_gain: float = Field(0.5, gt=0, le=1, description="fraction of the wall-force error corrected per servo period")
        servo_integral_gain: float = Field(
            0.5,
            ge=0,
            le=1,
            description="lateral walls while shearing: integral gain of the held wall velocity (0: proportional only)",
        )
        servo_integral_rate_limit: float = Field(
            1.0,
            ge=0,
            le=10,
            description="largest change of the held lateral velocity per servo period, x the axial wall speed (0: none)",
        )
        sigma3_tolerance: float = Field(
            0.10,
            gt=0,
            le=10,
            description="the run fails when a recorded sigma3 is off confining_pressure_Pa by more than this fraction",
        )
        sigma3_check_from_strain: float = Field(0.0, ge=0, le=0.5, description="axial strain from which the sigma3 check applies")
        sigma3_check_window_strain: float = Field(
            0.0,
            ge=0,
            le=0.05,
            description="the sigma3 check tests the trailing mean over this much axial strain (0: each sample)",
        )
        servo_every: int = Field(10, ge=1, description="steps between servo updates")
        check_every: int = Field(
            200, ge=10, description="most steps between health checks (fewer when a wall could move 1/4 of a diameter)"
        )
        record_every: int = Field(100, ge=10, description="steps between recorded samples when record_every_strain is 0")
        record_every_strain: float = Field(
            0.0005, ge=0, le=0.05, description="axial strain between recorded samples (0: use record_every)"
        )
        threads: int = Field(1, ge=1, le=64, description="OpenMP threads of the Yade run (yade -jN)")
        clump_spheres: int = Field(50, ge=1, le=200, description="'clumps': max spheres per clump")
        clump_target_coverage: float = Field(
            0.95, gt=0, le=1, description="'clumps': stop adding spheres once the union covers this volume fraction ..."
        )
        clump_target_rms: float = Field(
            0.05, gt=0, description="... and the RMS grain-surface-to-union distance is at most this many equivalent radii"
        )
        inflated_clump_spheres: int = Field(
            5,
            ge=1,
            le=200,
            description="'clumps_inflated': inscribed spheres per clump before the inflation to the grain's volume",
        )
        clump_resolution: int = Field(
            25,
            ge=8,
            le=120,
            description="level-set grid points per axis to fit clumps (odd: a grid point at a symmetric grain's centre)",
        )
        clump_discretization: int = Field(10, ge=0, description="Yade's grid for the clump mass of overlapping spheres")
        levelset_resolution: int = Field(25, ge=8, le=120, description="grid points per axis of each Yade LevelSet body")
        surface_nodes: int = Field(200, ge=10, description="surface nodes of each LevelSet body (thesis/issue: 200)")
        levelset_volume_tolerance: float = Field(
            0.05, gt=0, description="max relative difference of Yade's level-set volume from the grain's"
        )
        check_levelsets: bool = Field(True, description="validate level sets in Python before Yade sees them")
        max_overlap_fraction: float = Field(0.10, gt=0, description="blow-up: largest overlap / smaller diameter")
        max_kinetic_energy_ratio: float = Field(0.5, gt=0, description="blow-up: kinetic energy / (p * sample volume)")
        auto_tolerance_deg: float = Field(
            1.0, gt=0, description="auto: stop climbing when the peak friction angle changes by less [deg]"
        )
        auto_pilots: int = Field(
            3, ge=1, le=16, description="auto: pilot packings per rung, on the same seeds at every rung (paired)"
        )
        auto_pilot_grains: int = Field(
            125, ge=8, description="auto: grains in the pilot scene (below ~100 packing noise dominates the peak)"
        )
        allowed_warnings: tuple[str, ...] = Field((), description="substrings of Yade WARNING lines to accept")
        envelope_pressures_Pa: tuple[float, ...] = Field(
            (),
            description="run_many: further confining pressures [Pa] sheared for the Mohr-Coulomb envelope of the peaks",
        )
        envelope_packings: int = Field(
            2, ge=1, le=64, description="run_many: packings per population at each of envelope_pressures_Pa"
        )
        timeout_s: float = Field(7200.0, gt=0, description="wall-clock limit of one Yade run [s]")
        niceness: int = Field(0, ge=0, le=19, description="run Yade under nice -n")
        profile: bool = Field(False, description="add Yade's engine timings and the script's Python time to the result")
        servo_trace: bool = Field(
            False, description="write WORKDIR/servo_trace.npz, the lateral servo's state per call while shearing (docs/dem.md)"
        )

    # ------------------------------------------------------------------ public
    @classmethod
    def _conformance_inputs(cls, workdir) -> dict | None:
        """The conformance kit's run: 8 sphere grains to 2 % axial strain; None without the yade executable."""
        import shutil

        if shutil.which("yade") is None:
            return None
        return {
            "params": {
                "n_grains": 8,
                "fidelity": "spheres",
                "max_axial_strain": 0.02,
                "inertial_number": 5e-3,
                "sigma3_tolerance": 0.5,
            }
        }

    def run(self, population, rng: np.random.Generator, workdir: str | None = None) -> SimulationResult:
        P = self.params
        root = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="yade_triaxial_"))
        root.mkdir(parents=True, exist_ok=True)
        if P.fidelity != "auto":
            return self._run_level(population, P.fidelity, P.n_grains, rng, root)
        seeds = [int(x) for x in rng.integers(2**63, size=P.auto_pilots)]
        pilot = min(P.auto_pilot_grains, P.n_grains)
        ladder, chosen, why = [], None, ""
        for level in LADDER:
            runs = [
                self._run_level(
                    population,
                    level,
                    pilot,
                    np.random.default_rng(s),
                    root / f"pilot_{level}" / (f"seed{k}" if len(seeds) > 1 else ""),
                )
                for k, s in enumerate(seeds)
            ]
            peaks = [r.scalars["peak_friction_angle_deg"] for r in runs]
            step = {
                "fidelity": level,
                "peak_friction_angle_deg": float(np.mean(peaks)),
                "peaks_deg": peaks,
                "wall_time_s": float(sum(r.scalars["wall_time_s"] for r in runs)),
            }
            ladder.append(step)
            if len(ladder) >= 2:
                fine_enough, how = rung_change(ladder[-2]["peaks_deg"], peaks, P.auto_tolerance_deg, step)
                if fine_enough:
                    chosen = ladder[-2]["fidelity"]
                    why = f"{how} from {chosen} to {level} on {pilot}-grain pilots, so {chosen} is fine enough"
                    break
        if chosen is None:
            chosen = LADDER[-1]
            why = f"the peak friction angle was not shown to change by less than {P.auto_tolerance_deg} deg at any step: using the finest level"
        (root / "auto_ladder.json").write_text(json.dumps({"ladder": ladder, "chosen": chosen, "reason": why}, indent=1))
        result = self._run_level(population, chosen, P.n_grains, rng, root / f"run_{chosen}")
        result.scalars["auto_level_index"] = float(LADDER.index(chosen))
        result.files["auto_ladder"] = str(root / "auto_ladder.json")
        result.log = f"auto fidelity: chose {chosen}: {why}\n" + result.log
        return result

    def run_many(self, populations, packings: int = 8, seed: int = 0, workers: int = 2, out_dir: str | None = None) -> dict:
        """``packings`` packings per population in ``workers`` processes, compared by
        :func:`compare_mechanics` (table, CSV, JSON and the friction-mobilisation figure in
        ``out_dir``); the return value is a superset of the core's ``summarize_runs``."""
        out = out_dir or tempfile.mkdtemp(prefix="yade_mechanics_")
        return compare_mechanics(dict(populations), self, packings=packings, seed=seed, workers=workers, out_dir=out)

    # ------------------------------------------------------------------ scene
    def level_params(self, fidelity: str):
        """The parameters a level runs with: for ``levelset``, LEVELSET_DEFAULTS replace every
        one of those parameters the user did not set (explicit values always win)."""
        if fidelity != "levelset":
            return self.params
        unset = {k: v for k, v in LEVELSET_DEFAULTS.items() if k not in self.params.model_fields_set}
        return self.params.model_copy(update=unset)

    def build_scene(self, population, fidelity: str, n_grains: int, rng: np.random.Generator) -> tuple[dict, dict]:
        """Scene parameters (JSON-able) and arrays (npz) for the Yade script."""
        P = self.level_params(fidelity)
        shapes = list(population.shapes)
        index = draw_grains(len(shapes), n_grains, rng)
        rot = random_rotations(n_grains, rng)
        unique = np.unique(index)
        d_eq_units = {int(u): (6.0 * shapes[u].volume / np.pi) ** (1.0 / 3.0) for u in unique}
        scale = P.length_scale or P.mean_diameter_m / float(np.mean([d_eq_units[int(i)] for i in index]))
        local = {}
        for u in unique:
            s = shapes[int(u)].in_principal_frame().scaled(scale)
            info = {
                "volume": float(s.volume),
                "d_eq": (6.0 * s.volume / np.pi) ** (1.0 / 3.0),
                "r_circ": float(np.linalg.norm(np.asarray(s.mesh.vertices), axis=1).max()),
            }
            if fidelity in ("clumps", "clumps_inflated"):
                info.update(clump_geometry(s, P, fidelity))
                centers, radii = info["clump_centers"], info["clump_radii"]
                info["r_circ"] = max(info["r_circ"], float((np.linalg.norm(centers, axis=1) + radii).max()))
            elif fidelity == "levelset":
                ls = s.with_levelset(P.levelset_resolution).levelset
                if P.check_levelsets:
                    check_levelset(ls, int(u))
                info.update(ls=ls)
            local[int(u)] = info
        r_circ = np.array([local[int(i)]["r_circ"] for i in index])
        if P.packing == "random":
            centres, box_min, box_max = random_sequential_packing(
                r_circ * (1.0 + P.packing_gap), P.sample_aspect, P.packing_solid_fraction, rng
            )
        else:
            centres, box_min, box_max = jittered_lattice(r_circ, P.sample_aspect, P.packing_gap, rng)
        check_no_overlap(centres, r_circ, box_min, box_max)
        q = rot.as_quat()  # scipy: (x, y, z, w)
        arrays = {
            "positions": centres,
            "quaternions": np.column_stack([q[:, 3], q[:, :3]]),
            "volumes": np.array([local[int(i)]["volume"] for i in index]),
            "diameters": np.array([local[int(i)]["d_eq"] for i in index]),
            "parent_index": index.astype(np.int64),
        }
        if fidelity in ("clumps", "clumps_inflated"):
            cs = [local[int(i)] for i in index]
            arrays["clump_centers"] = np.concatenate([c["clump_centers"] for c in cs])
            arrays["clump_radii"] = np.concatenate([c["clump_radii"] for c in cs])
            arrays["clump_offsets"] = np.concatenate([[0], np.cumsum([len(c["clump_radii"]) for c in cs])]).astype(np.int64)
            arrays["clump_union_volumes"] = np.array([c["clump_union"] for c in cs])
        elif fidelity == "levelset":
            lss = [local[int(i)]["ls"] for i in index]
            arrays["ls_values"] = np.concatenate([ls.values.ravel() for ls in lss]).astype(np.float64)
            arrays["ls_shapes"] = np.array([ls.shape for ls in lss], np.int64)
            arrays["ls_origins"] = np.array([ls.origin for ls in lss])
            arrays["ls_spacings"] = np.array([ls.spacing for ls in lss])
            arrays["ls_offsets"] = np.concatenate([[0], np.cumsum([ls.values.size for ls in lss])]).astype(np.int64)
        d_mean = float(arrays["diameters"].mean())
        kn = P.young_modulus_Pa * d_mean
        strain_rate = P.inertial_number / (d_mean * np.sqrt(P.density / P.confining_pressure_Pa))
        compaction_rate = P.compaction_inertial_number / (d_mean * np.sqrt(P.density / P.confining_pressure_Pa))
        v_mix = P.mixing_speed * np.sqrt(P.confining_pressure_Pa / P.density)
        directions = rng.normal(size=(n_grains, 3))
        arrays["mixing_velocities"] = v_mix * directions / np.linalg.norm(directions, axis=1, keepdims=True)
        masses = P.density * arrays["volumes"]
        mass_floor = P.mass_floor_fraction * float(masses.mean())
        dt = P.timestep_safety * np.sqrt(max(float(masses.min()), mass_floor) / kn)  # the script's cap
        # per-grain inertial number with each grain's (scaled) density: the mass-scaled small
        # grains are the least quasi-static ones
        rho_eff = np.maximum(masses, mass_floor) / arrays["volumes"]
        inertial_max = float(np.max(strain_rate * arrays["diameters"] * np.sqrt(rho_eff / P.confining_pressure_Pa)))
        mixing_distance = P.mixing_distance if P.mixing_distance is not None else (1.0 if P.packing == "lattice" else 0.0)
        scene = {
            "mixing_steps": int(np.ceil(mixing_distance * d_mean / (v_mix * dt))),
            "fidelity": fidelity,
            "density": P.density,
            "kn": kn,
            "ks": P.shear_ratio * kn,
            "friction_deg": P.friction_deg,
            "compaction_friction_deg": P.friction_deg if P.compaction_friction_deg is None else P.compaction_friction_deg,
            "confining_pressure": P.confining_pressure_Pa,
            "damping": P.damping,
            "compaction_damping": P.damping if P.compaction_damping is None else P.compaction_damping,
            "timestep_safety": P.timestep_safety,
            "strain_rate": float(strain_rate),
            "loose_strain_rate": 2.0
            * P.loose_wall_speed
            * float(np.sqrt(P.confining_pressure_Pa / P.density))
            / float(box_max[2] - box_min[2]),
            "loose_end_coordination": P.loose_end_coordination,
            "max_wall_speed": 0.5 * compaction_rate * float(box_max[2] - box_min[2]),
            "max_axial_strain": P.max_axial_strain,
            "pressure_tol": P.pressure_tol,
            "porosity_plateau_tol": P.porosity_plateau_tol,
            "compaction_plateau_tol": P.compaction_plateau_tol,
            "plateau_window": P.plateau_window,
            "unbalanced_force_tol": P.unbalanced_force_tol,
            "max_hydrostatic_steps": P.max_hydrostatic_steps,
            "servo_gain": P.servo_gain,
            "servo_integral_gain": P.servo_integral_gain,
            "servo_integral_rate_limit": P.servo_integral_rate_limit,
            "sigma3_tolerance": P.sigma3_tolerance,
            "sigma3_check_from_strain": P.sigma3_check_from_strain,
            "sigma3_check_window_strain": P.sigma3_check_window_strain,
            "servo_every": P.servo_every,
            "check_every": P.check_every,
            "record_every": P.record_every,
            "record_every_strain": P.record_every_strain,
            "mass_floor_kg": mass_floor,
            "inertial_number_max": inertial_max,
            "clump_discretization": P.clump_discretization,
            "surface_nodes": P.surface_nodes,
            "levelset_volume_tolerance": P.levelset_volume_tolerance,
            "max_overlap_fraction": P.max_overlap_fraction,
            "max_kinetic_energy_ratio": P.max_kinetic_energy_ratio,
            "box_min": box_min.tolist(),
            "box_max": box_max.tolist(),
            "length_scale_m": scale,
            "mean_diameter_m": d_mean,
            "inertial_number": mechanics.inertial_number(strain_rate, d_mean, P.density, P.confining_pressure_Pa),
            "profile": P.profile,
            "servo_trace": P.servo_trace,
        }
        if fidelity in ("clumps", "clumps_inflated"):
            scene["clump_mean_spheres"] = float(np.mean([len(local[int(i)]["clump_radii"]) for i in index]))
            for k in CLUMP_MEASURES:
                scene[f"clump_mean_{k}"] = float(np.mean([local[int(i)][f"clump_{k}"] for i in index]))
        return scene, arrays

    def _run_level(self, population, fidelity: str, n_grains: int, rng: np.random.Generator, workdir: Path) -> SimulationResult:
        P = self.level_params(fidelity)
        if P.boundary == "periodic" and fidelity == "levelset":
            raise SimulationError(
                "boundary 'periodic' takes spheres and clumps: Yade's level-set bodies do not cross a periodic cell's "
                "faces; use boundary 'walls' for fidelity 'levelset'",
                phase="setup",
            )
        workdir.mkdir(parents=True, exist_ok=True)
        for stale in ("result.json", "series.npz", "failed_state.yade.gz", "progress.log", "servo_trace.npz"):
            (workdir / stale).unlink(missing_ok=True)
        t0 = time.perf_counter()
        scene, arrays = self.build_scene(population, fidelity, n_grains, rng)
        (workdir / "scene.json").write_text(json.dumps(scene, indent=1))
        np.savez(workdir / "scene.npz", **arrays)
        t_build = time.perf_counter() - t0
        script = "peri_triaxial_scene.py" if P.boundary == "periodic" else "triaxial_scene.py"
        result, series, log = run_yade_scene(
            workdir, P.timeout_s, tuple(P.allowed_warnings), P.niceness, script=script, threads=P.threads
        )
        series = {k: v for k, v in series.items()}
        series["friction_angle_deg"] = mechanics.mobilised_friction_angle(series["sigma1_Pa"], series["sigma3_Pa"])
        health_check_series(series, workdir)
        scalars = {k: float(v) for k, v in result.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        sigma_h = np.asarray(result["hydro_stress_tensor_Pa"])
        inv = mechanics.stress_invariants(sigma_h)
        scalars.update(
            {
                "hydro_p_Pa": inv["p"],
                "hydro_J2_Pa2": inv["J2"],
                "hydro_q_Pa": inv["q"],
                "inertial_number": float(scene["inertial_number"]),
                "inertial_number_max": float(scene["inertial_number_max"]),
                "mass_floor_fraction": P.mass_floor_fraction,
                "strain_rate_per_s": float(scene["strain_rate"]),
                "mean_diameter_m": scene["mean_diameter_m"],
                "length_scale_m": scene["length_scale_m"],
                "build_time_s": t_build,
                "wall_time_s": time.perf_counter() - t0,
                "fidelity_index": float(FIDELITIES.index(fidelity)),
                "periodic_cell": float(P.boundary == "periodic"),
            }
        )
        for k in ("clump_mean_spheres", *(f"clump_mean_{m}" for m in CLUMP_MEASURES)):
            if k in scene:
                scalars[k] = scene[k]
        for i, name in enumerate("xyz"):
            for j, name2 in enumerate("xyz"):
                scalars[f"hydro_sigma_{name}{name2}_Pa"] = float(sigma_h[i, j])
        scalars.update(
            mechanics.peak(series["axial_strain"], series["friction_angle_deg"], series["sigma1_Pa"], P.peak_window_strain)
        )
        eps, ev = series["axial_strain"], series["volumetric_strain"]
        scalars.update(mechanics.critical_state(eps, series["friction_angle_deg"], ev, P.critical_window_strain))
        scalars.update(mechanics.dilatancy_angle(eps, ev, scalars["axial_strain_at_peak"], P.dilatancy_window_strain))
        scalars.update(mechanics.secant_modulus_50(eps, series["sigma1_Pa"] - series["sigma3_Pa"]))
        if "mechanical_coordination" in series:  # rattlers excluded, over the critical-state window
            last = eps >= scalars["critical_window_from_strain"]
            scalars["critical_mechanical_coordination"] = float(np.mean(series["mechanical_coordination"][last]))
        scalars["confining_pressure_Pa"] = P.confining_pressure_Pa
        files = {
            "scene": str(workdir / "scene.json"),
            "log": str(workdir / "yade.log"),
            "series": str(workdir / "series.npz"),
            "result": str(workdir / "result.json"),
        }
        if (workdir / "servo_trace.npz").exists():
            files["servo_trace"] = str(workdir / "servo_trace.npz")
        fig = workdir / "friction_mobilisation.png"
        plot_mobilisation({fidelity: [series]}, fig, title=f"{n_grains} grains, {fidelity}")
        files["figure"] = str(fig)
        warnings = check_log(log, tuple(P.allowed_warnings))
        scalars["yade_warnings"] = float(len(warnings))
        text = (
            f"{fidelity}: {n_grains} grains, I = {scene['inertial_number']:.2g}, dt = {result['dt_s']:.3g} s, "
            f"{result['total_steps']} steps in {result['wall_time_s']:.1f} s\n"
        )
        if warnings:
            text += f"{len(warnings)} Yade warning(s) recorded (level-set ray tracing on non-convex grains), e.g. {warnings[0]}\n"
        return SimulationResult(scalars=scalars, series=series, files=files, log=text)


CLUMP_MEASURES = ("coverage", "surface_error", "surface_rms", "union_surface_rms", "union_volume_ratio")


def rung_change(before: list[float], after: list[float], tolerance: float, record: dict) -> tuple[bool, str]:
    """Is the finer rung's peak within ``tolerance`` of the coarser one's? On paired pilots (one
    seed each, both rungs) the TOST's 90 % interval of the change must lie inside ±tolerance; on
    one pilot, the change itself must (that pilot's packing noise, 1-3 deg at 125 grains, is not
    accounted). Records change_deg and the test in ``record``; returns (fine enough, why)."""
    from shapeclone.mechanics import paired_equivalence_test

    change = abs(float(np.mean(after)) - float(np.mean(before)))
    record["change_deg"] = change
    if len(after) < 2:
        return change < tolerance, f"peak friction angle changed by {change:.2f} deg (< {tolerance} deg on one pilot)"
    eq = paired_equivalence_test(before, after, tolerance)
    record["equivalence"] = eq
    return eq["equivalent"], (
        f"the 90 % interval of the paired change over {len(after)} pilots, [{eq['ci_low']:+.2f}, {eq['ci_high']:+.2f}] deg, "
        f"{'lies inside' if eq['equivalent'] else 'reaches beyond'} ±{tolerance} deg"
    )


def clump_geometry(shape, P, fidelity: str) -> dict:
    """The clump of one grain (in its principal frame, metres) for the Yade scene, and its fit measures.

    'clumps': :func:`~grains.dem.clumps.fit_clump` to the coverage and RMS targets, not inflated;
    'clumps_inflated': ``inflated_clump_spheres`` inscribed spheres of greatest union coverage,
    scaled about the centroid until the union has the grain's volume."""
    ls = shape.with_levelset(P.clump_resolution).levelset
    if fidelity == "clumps":
        fit = fit_clump(ls, P.clump_spheres, P.clump_target_coverage, P.clump_target_rms)
        centers, radii, union = fit.centers, fit.radii, fit.union_volume
    else:
        fit = clump_from_levelset(ls, P.inflated_clump_spheres)
        grow = (fit.grain_volume / fit.union_volume) ** (1.0 / 3.0)
        centers, radii, union = fit.centers * grow, fit.radii * grow, fit.union_volume * grow**3
    return {
        "clump_centers": centers,
        "clump_radii": radii,
        "clump_union": union,
        "clump_coverage": fit.coverage,
        "clump_surface_error": fit.surface_error_mean,
        "clump_surface_rms": fit.surface_rms,
        "clump_union_surface_rms": fit.union_surface_rms,
        "clump_union_volume_ratio": union / float(shape.volume),
    }


def check_levelset(ls, label: int | str) -> None:
    """Raise SimulationError (phase 'setup') for a level set Yade would mis-handle silently."""
    v = ls.values
    if not (v < 0).any():
        raise SimulationError(
            f"grain {label}: level set has no inside point (all values >= 0); pass a signed distance, negative inside",
            phase="setup",
            step=0,
        )
    if ls.inside_fraction_at_border() > 0:
        raise SimulationError(
            f"grain {label}: level set is inside (< 0) on the grid border; pad the grid (levelset_padding >= 2)",
            phase="setup",
            step=0,
        )
    g = ls.gradient_norm_near_surface()
    if len(g) == 0 or not (0.7 < float(np.median(g)) < 1.3):
        raise SimulationError(
            f"grain {label}: level set is not a signed distance (median |grad phi| near the surface "
            f"{float(np.median(g)) if len(g) else float('nan'):.2f}, expected ~1)",
            phase="setup",
            step=0,
        )


def health_check_series(series: dict[str, np.ndarray], workdir: Path) -> None:
    """The run finished: check the series themselves make sense."""
    for k, v in series.items():
        if not np.all(np.isfinite(v)):
            raise SimulationError(f"series {k} of {workdir} has NaN values", phase="triaxial")
    if len(series["axial_strain"]) < 3:
        raise SimulationError(
            f"only {len(series['axial_strain'])} samples were recorded in {workdir}; lower record_every", phase="triaxial"
        )


# ---------------------------------------------------------------------- figure
def plot_mobilisation(curves: dict[str, list[dict[str, np.ndarray]]], path: str | Path, title: str = "") -> Path:
    """Mobilised friction angle vs axial strain (thesis Fig 15): one colour per population, the
    mean over packings as a line and the min-max spread over packings as a band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for k, (name, runs) in enumerate(curves.items()):
        colour = f"C{k}"
        top = min(float(np.max(r["axial_strain"])) for r in runs)
        grid = np.linspace(0.0, top, 200)
        ys = np.array([np.interp(grid, r["axial_strain"], r["friction_angle_deg"]) for r in runs])
        ax.plot(100 * grid, ys.mean(axis=0), color=colour, label=f"{name} (n={len(runs)})")
        if len(runs) > 1:
            ax.fill_between(100 * grid, ys.min(axis=0), ys.max(axis=0), color=colour, alpha=0.25, lw=0)
    ax.set_xlabel("axial strain [%]")
    ax.set_ylabel("mobilised friction angle [deg]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


#: the series each packing hands back for the report's curves
CURVES = ("axial_strain", "friction_angle_deg", "volumetric_strain", "sigma1_Pa", "sigma3_Pa")


def plot_triaxial_curves(curves: dict[str, list[dict[str, np.ndarray]]], path: str | Path, title: str = "") -> Path:
    """Deviator stress q, volumetric strain and mobilised friction angle against axial strain: one
    colour per population, the mean over packings as a line and their min-max spread as a band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("deviator stress q = σ1 - σ3 [kPa]", lambda r: 1e-3 * (r["sigma1_Pa"] - r["sigma3_Pa"])),
        ("volumetric strain [%] (compression +)", lambda r: 100 * r["volumetric_strain"]),
        ("mobilised friction angle [deg]", lambda r: r["friction_angle_deg"]),
    )
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=110)
    for k, (name, runs) in enumerate(curves.items()):
        runs = [r for r in runs if all(c in r for c in CURVES)]
        if not runs:
            continue
        top = min(float(np.max(r["axial_strain"])) for r in runs)
        grid = np.linspace(0.0, top, 200)
        for ax, (label, of) in zip(axes, panels):
            ys = np.array([np.interp(grid, r["axial_strain"], of(r)) for r in runs])
            ax.plot(100 * grid, ys.mean(axis=0), color=f"C{k}", label=f"{name} (n={len(runs)})")
            if len(runs) > 1:
                ax.fill_between(100 * grid, ys.min(axis=0), ys.max(axis=0), color=f"C{k}", alpha=0.25, lw=0)
            ax.set(xlabel="axial strain [%]", ylabel=label)
            ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_envelopes(states: dict[str, tuple[np.ndarray, np.ndarray]], envelopes: dict[str, dict], path: str | Path) -> Path:
    """The failure states' Mohr circle tops (s, t) and each population's fitted Mohr-Coulomb line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2), dpi=110)
    for k, (name, (s3, s1)) in enumerate(states.items()):
        s, t = 0.5e-3 * (s1 + s3), 0.5e-3 * (s1 - s3)
        ax.scatter(s, t, color=f"C{k}", s=18, label=name)
        env = envelopes[name]
        if np.isfinite(env["friction_angle_deg"]):
            phi = np.radians(env["friction_angle_deg"])
            x = np.linspace(0.0, 1.05 * float(np.max(s)), 50)
            ax.plot(
                x,
                1e-3 * env["cohesion_Pa"] * np.cos(phi) + x * np.sin(phi),
                color=f"C{k}",
                label=f"φ' = {env['friction_angle_deg']:.1f}°, c' = {1e-3 * env['cohesion_Pa']:.1f} kPa",
            )
    ax.set(xlabel="s = (σ1 + σ3)/2 at peak [kPa]", ylabel="t = (σ1 - σ3)/2 at peak [kPa]", title="Mohr-Coulomb envelope")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- comparison
COMPARED = (
    "peak_friction_angle_deg",
    "critical_friction_angle_deg",
    "dilatancy_angle_deg",
    "critical_dilatancy_rate",
    "axial_strain_at_peak",
    "sigma1_at_peak_Pa",
    "hydro_porosity",
    "hydro_p_Pa",
    "hydro_J2_Pa2",
    "hydro_coordination",
    "hydro_mechanical_coordination",
    "critical_mechanical_coordination",
    "e50_Pa",
    "hydro_height_m",
)


#: per-packing row field -> (scalar, factor): the figures the twin verdict rests on (issue schema)
PACKING_FIGURES = {
    "peak_phi_deg": ("peak_friction_angle_deg", 1.0),
    "critical_phi_deg": ("critical_friction_angle_deg", 1.0),
    "dilatancy_deg": ("dilatancy_angle_deg", 1.0),
    "porosity": ("hydro_porosity", 1.0),
    "sigma1_peak_kpa": ("sigma1_at_peak_Pa", 1e-3),
    "axial_strain_at_peak": ("axial_strain_at_peak", 1.0),
    "critical_dilatancy_rate": ("critical_dilatancy_rate", 1.0),
    "coordination": ("hydro_coordination", 1.0),
    "mechanical_coordination": ("hydro_mechanical_coordination", 1.0),
    "e50_mpa": ("e50_Pa", 1e-6),
    "confining_pressure_kpa": ("confining_pressure_Pa", 1e-3),
    "wall_time_s": ("wall_time_s", 1.0),
}


def packing_rows(keys: list[tuple[str, int]], results: list) -> list[dict]:
    """One row per packing: population, seed and the PACKING_FIGURES, so every verdict can be recomputed."""
    return [
        {"population": name, "seed": seed, **{f: float(r[0].get(k, np.nan)) * u for f, (k, u) in PACKING_FIGURES.items()}}
        for (name, seed), r in zip(keys, results)
    ]


def absolute_margins(simulator, first_runs: list[dict]) -> dict[str, float]:
    """The simulator's TOST margins, relative ones turned absolute on the first population's mean."""
    margins = dict(getattr(simulator, "equivalence_margins", {}))
    for k, fraction in getattr(simulator, "relative_equivalence_margins", {}).items():
        margins[k] = fraction * abs(float(np.nanmean([r.get(k, np.nan) for r in first_runs])))
    return margins


def equivalence_table(summary: dict, margins: dict[str, float]) -> dict:
    """ "B - A" -> metric -> the TOST result (margin, 90 % CI, p, equivalent) for every metric with a margin."""
    return {
        key: {m: diffs[m]["equivalence"] for m in margins if m in diffs and "equivalence" in diffs[m]}
        for key, diffs in summary["differences"].items()
    }


def envelope_jobs(populations: dict, simulator, seed: int, out: Path) -> tuple[list, list]:
    """The packings sheared at each further confining pressure (``envelope_pressures_Pa``), each
    population alike, on seeds of their own: jobs for _one_packing and their (population, seed)."""
    P = simulator.params
    extra = [float(p) for p in getattr(P, "envelope_pressures_Pa", ()) if float(p) != P.confining_pressure_Pa]
    n = getattr(P, "envelope_packings", 0)
    seeds = np.random.SeedSequence([seed, 1]).spawn(max(len(extra) * len(populations) * n, 1))
    jobs, keys = [], []
    for j, pressure in enumerate(extra):
        at = type(simulator)(**{**simulator.get_params(), "confining_pressure_Pa": pressure, "envelope_pressures_Pa": ()})
        for k in range(n):
            for p_i, (name, pop) in enumerate(populations.items()):
                s = int(seeds[(j * len(populations) + p_i) * n + k].generate_state(1)[0])
                jobs.append((at, pop, s, str(out / f"{name}_{pressure / 1e3:g}kPa_packing{k}")))
                keys.append((name, s))
    return jobs, keys


def envelope_summary(keys, results, env_keys, env_results, names: list[str], seed: int, resamples: int = 2000) -> dict:
    """Each population's Mohr-Coulomb envelope of its peak states at every confining pressure, and
    the differences against the first population with 95 % bootstrap intervals (packings resampled
    within each pressure)."""
    states: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name in names:
        rows = [r[0] for (n, _s), r in zip(keys + env_keys, list(results) + list(env_results)) if n == name]
        states[name] = (
            np.array([r["confining_pressure_Pa"] for r in rows], float),
            np.array([r.get("sigma1_at_peak_Pa", np.nan) for r in rows], float),
        )
    fits = {name: mechanics.mohr_coulomb_envelope(*states[name]) for name in names}
    rng = np.random.default_rng([seed, 2])

    def resampled(s3, s1):
        idx = np.concatenate([rng.choice(np.flatnonzero(s3 == p), np.sum(s3 == p)) for p in np.unique(s3)])
        return mechanics.mohr_coulomb_envelope(s3[idx], s1[idx])

    differences = {}
    for name in names[1:]:
        boots = [(resampled(*states[name]), resampled(*states[names[0]])) for _ in range(resamples)]
        diff = {}
        for key in ("friction_angle_deg", "cohesion_Pa", "friction_angle_c0_deg"):
            d = np.array([b[key] - a[key] for b, a in boots])
            d = d[np.isfinite(d)]
            lo, hi = np.percentile(d, [2.5, 97.5]) if len(d) else (np.nan, np.nan)
            diff[key] = {"difference": fits[name][key] - fits[names[0]][key], "ci_low": float(lo), "ci_high": float(hi)}
        differences[f"{name} - {names[0]}"] = diff
    pressures = sorted({float(p) for name in names for p in states[name][0]})
    return {"pressures_Pa": pressures, "populations": fits, "differences": differences, "resamples": resamples, "_states": states}


def envelope_sentence(envelope: dict) -> str:
    kpa = " / ".join(f"{1e-3 * p:g}" for p in envelope["pressures_Pa"])
    fits = "; ".join(
        f"{name} φ' = {f['friction_angle_deg']:.1f}°, c' = {1e-3 * f['cohesion_Pa']:.1f} kPa (c' = 0: φ' = {f['friction_angle_c0_deg']:.1f}°)"
        for name, f in envelope["populations"].items()
    )
    diffs = "; ".join(
        f"{key}: Δφ' = {d['friction_angle_deg']['difference']:+.2f}° (95 % bootstrap CI [{d['friction_angle_deg']['ci_low']:+.2f}, {d['friction_angle_deg']['ci_high']:+.2f}]°)"
        for key, d in envelope["differences"].items()
    )
    return f"Mohr-Coulomb envelope of the peaks at {kpa} kPa: {fits}." + (f" {diffs}." if diffs else "")


def _one_packing(args):
    """(scalars, curves, None), or ({}, {}, the failure's sentence): one packing's failure does not end a campaign."""
    simulator, population, seed, workdir = args
    log.info("DEM packing %s started", Path(workdir).name)
    t0 = time.perf_counter()
    try:
        res = simulator.run(population, np.random.default_rng(seed), workdir)
    except SimulationError as e:
        log.warning("DEM packing %s failed after %.0f s: %s", Path(workdir).name, time.perf_counter() - t0, e)
        return {}, {}, str(e)
    log.info("DEM packing %s finished in %.0f s", Path(workdir).name, time.perf_counter() - t0)
    return res.scalars, {k: res.series[k] for k in CURVES if k in res.series}, None


def drop_failed(keys: list, jobs: list, results: list, populations) -> tuple[list, list, list[dict]]:
    """The packings that ran, and a row per failed one (population, seed, folder, sentence); a
    population left by its failures with fewer than two packings (or none, of one asked) is a
    SimulationError naming them."""
    failed = [
        {"population": name, "seed": s, "workdir": job[3], "error": r[2]}
        for (name, s), job, r in zip(keys, jobs, results)
        if r[2] is not None
    ]
    kept = [(k, r) for k, r in zip(keys, results) if r[2] is None]
    for name in populations:
        asked = sum(1 for n, _s in keys if n == name)
        lost = [f for f in failed if f["population"] == name]
        if lost and asked - len(lost) < min(2, asked):
            lines = "; ".join(f"{f['workdir']}: {f['error']}" for f in lost)
            raise SimulationError(f"{asked - len(lost)} of {asked} packings of {name} ran, too few to compare: {lines}")
    return [k for k, _r in kept], [r for _k, r in kept], failed


def compare_mechanics(
    populations: dict, simulator: Simulator, packings: int = 8, seed: int = 0, workers: int = 2, out_dir: str | Path = "mechanics"
) -> dict:
    """Run ``packings`` independent packings (seeds) of each population, in ``workers`` processes
    (each an independent Yade subprocess), and compare them.

    Returns the core's :func:`shapeclone.mechanics.summarize_runs` shape ("populations": name ->
    scalar -> {n, mean, std, ci_low, ci_high}; "differences": "B - A" -> scalar -> {difference,
    ci_low, ci_high, relative_percent}, each population against the first; "runs") plus
    "table": {population: {metric: {n, mean, std, ci_low, ci_high, values}}} for the compared
    metrics (with their per-packing "values"), "files", and "text" /
    "tables" / "figures" that the likeness report shows as its mechanics section. Writes
    mechanics.json, mechanics.csv, mechanics_summary.json and friction_mobilisation.png to
    ``out_dir``.
    """
    from concurrent.futures import ProcessPoolExecutor

    from shapeclone.mechanics import mean_ci, summarize_runs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(len(populations) * packings)
    jobs, keys = [], []
    # interleaved (packing 0 of every population, then packing 1, ...): the runs finished at any
    # moment are balanced across populations; the seeds are the same as population by population
    for k in range(packings):
        for p_i, (name, pop) in enumerate(populations.items()):
            s = int(seeds[p_i * packings + k].generate_state(1)[0])
            jobs.append((simulator, pop, s, str(out / f"{name}_packing{k}")))
            keys.append((name, s))
    env_jobs, env_keys = envelope_jobs(populations, simulator, seed, out)
    if workers > 1 and len(jobs) + len(env_jobs) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs) + len(env_jobs))) as pool:
            results = list(pool.map(_one_packing, jobs + env_jobs))
    else:
        results = [_one_packing(j) for j in jobs + env_jobs]
    results, env_results = results[: len(jobs)], results[len(jobs) :]
    keys, results, failed = drop_failed(keys, jobs, results, populations)
    if env_jobs:
        env_keys, env_results, env_failed = drop_failed(env_keys, env_jobs, env_results, populations)
        failed += env_failed
    per_pop: dict[str, list] = {name: [] for name in populations}
    for (name, _s), r in zip(keys, results):
        per_pop[name].append(r)
    margins = absolute_margins(simulator, [r[0] for r in per_pop[next(iter(populations))]])
    summary = summarize_runs(
        {name: [SimulationResult(scalars=r[0]) for r in runs] for name, runs in per_pop.items()},
        str(out),
        margins=margins,
    )
    # the compared metrics with their per-packing values beside the core's intervals
    table = {}
    for name, runs in per_pop.items():
        table[name] = {}
        for m in COMPARED:
            vals = [r[0].get(m, np.nan) for r in runs]
            table[name][m] = {**summary["populations"][name].get(m, mean_ci(vals)), "values": vals}
    names = list(populations)
    fig = plot_mobilisation(
        {name: [r[1] for r in runs] for name, runs in per_pop.items()},
        out / "friction_mobilisation.png",
        title=f"{simulator.params.n_grains} grains, {packings} packing{'s' if packings != 1 else ''} each",
    )
    curves = plot_triaxial_curves(
        {name: [r[1] for r in runs] for name, runs in per_pop.items()},
        out / "triaxial_curves.png",
        title=f"{simulator.params.n_grains} grains, {packings} packing{'s' if packings != 1 else ''} each, σ3 = {1e-3 * simulator.params.confining_pressure_Pa:g} kPa",
    )
    files = {
        "json": str(out / "mechanics.json"),
        "csv": str(out / "mechanics.csv"),
        "summary": str(out / "mechanics_summary.json"),
        "figure": str(fig),
        "curves": str(curves),
    }
    figures = {"friction mobilisation (mean, min-max band over packings)": str(fig), "q, ε_v and φ against ε_a": str(curves)}
    envelope = None
    if env_jobs:
        envelope = envelope_summary(keys, results, env_keys, env_results, names, seed)
        files["envelope"] = figures["Mohr-Coulomb envelope of the peaks"] = str(
            plot_envelopes(envelope.pop("_states"), envelope["populations"], out / "mohr_coulomb.png")
        )
    rows = [
        {
            "population": name,
            "metric": m,
            "mean": table[name][m]["mean"],
            "ci95_low": table[name][m]["ci_low"],
            "ci95_high": table[name][m]["ci_high"],
            "n": table[name][m]["n"],
        }
        for name in names
        for m in COMPARED
    ]
    rows += [
        {
            "population": key,
            "metric": m,
            "mean": diffs[m]["difference"],
            "ci95_low": diffs[m]["ci_low"],
            "ci95_high": diffs[m]["ci_high"],
            "n": packings,
        }
        for key, diffs in summary["differences"].items()
        for m in COMPARED
        if m in diffs
    ]
    P = simulator.params
    text = (
        f"Drained triaxial test on Yade ({P.fidelity}, {P.n_grains} grains, {packings} packings per population, "
        f"confining pressure {P.confining_pressure_Pa:g} Pa, to {100 * P.max_axial_strain:g} % axial strain): means with "
        f"Student-t 95 % intervals over packings; differences against {names[0]} with Welch's 95 % interval."
    )
    from grains.report.mechanics import triaxial_report_fields

    if envelope:
        text += " " + envelope_sentence(envelope)
    if failed:
        text += (
            f" {len(failed)} packing{'s' if len(failed) != 1 else ''} failed and {'are' if len(failed) != 1 else 'is'} left out: "
            + "; ".join(f"{f['population']} seed {f['seed']} ({f['error'].split(':')[0]})" for f in failed)
            + "."
        )
    report = {
        **summary,
        "packings": packing_rows(keys, results),
        "failed_packings": failed,
        **({"envelope": envelope, "envelope_packings": packing_rows(env_keys, env_results)} if envelope else {}),
        "equivalence": equivalence_table(summary, margins),
        "table": table,
        "files": files,
        "packings_per_population": packings,
        "seed": seed,
        "simulator": simulator.get_params(),
        **triaxial_report_fields(summary, text),
        "tables": {"mechanics": rows},
        "figures": figures,
    }
    (out / "mechanics.json").write_text(json.dumps(report, indent=1, default=float))
    import csv

    with open(out / "mechanics.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["population", "metric", "mean", "ci95_low", "ci95_high", "n"])
        for r in rows:
            w.writerow([r["population"], r["metric"], r["mean"], r["ci95_low"], r["ci95_high"], r["n"]])
    return report
