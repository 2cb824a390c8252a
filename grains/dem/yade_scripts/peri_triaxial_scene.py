# Run by Yade (its own Python 3.11, numpy):  yade -j1 -n -x peri_triaxial_scene.py WORKDIR
#
# The triaxial test in a periodic cell instead of six walls (scene "boundary": "periodic"), to
# measure what the walls do. Reads the same WORKDIR/scene.json and scene.npz as triaxial_scene.py
# (spheres or clumps; the cell is the packing's box), and writes the same result.json and
# series.npz. A servo on the cell's velocity gradient (cell_servo) drives it:
#   1. isotropic compression to the confining pressure, frictionless (compaction_friction_deg),
#      then with friction until the pressure is within pressure_tol and the unbalanced force is
#      below unbalanced_force_tol;
#   2. axial compression at the scene's strain rate with the two lateral stresses held at the
#      confining pressure, to the target axial strain.
# The stress is Yade's Love-Weber average over the cell (utils.getStress), the time step
# GlobalStiffnessTimeStepper's (contact stiffness, rotations included). A NaN stress or a phase
# past its step budget writes result.json with status "failed" and exits 3.
import json
import math
import os
import sys
import time

import numpy as np
from yade import *  # noqa: F401,F403  (O, FrictMat, engines, ...)
from yade import utils

sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))  # yade_scripts: grain_bodies.py
from grain_bodies import add_sphere_or_clump_grains, coordination_numbers, read_scene, run_counts  # noqa: E402

WORKDIR, P, G = read_scene()
FIDELITY = P["fidelity"]
N = int(len(G["positions"]))
RHO, KN, KS = float(P["density"]), float(P["kn"]), float(P["ks"])
PRESSURE = float(P["confining_pressure"])
SAFETY = float(P["timestep_safety"])
T_START = time.time()
PHASE = ["setup"]


def write_result(payload):
    with open(os.path.join(WORKDIR, "result.json"), "w") as fh:
        json.dump(payload, fh, indent=1, default=float)


def fail(reason):
    write_result({"status": "failed", "phase": PHASE[0], "step": int(O.iter), "reason": reason, "state_file": ""})
    print(f"SHAPECLONE_FAILED phase={PHASE[0]} step={O.iter} reason={reason}", flush=True)
    os._exit(3)


def progress(note):
    with open(os.path.join(WORKDIR, "progress.log"), "a") as fh:
        fh.write(f"{time.time() - T_START:8.1f} s  {PHASE[0]:<11} step {O.iter:>8}  {note}\n")


if FIDELITY not in ("spheres", "clumps", "clumps_inflated"):
    fail(f"the periodic cell takes spheres and clumps, not {FIDELITY!r} (use boundary 'walls')")

lo, hi = np.array(P["box_min"], float), np.array(P["box_max"], float)
O.periodic = True
O.cell.setBox(*[float(x) for x in hi - lo])
grain_mat = O.materials.append(
    FrictMat(density=RHO, young=1.0, poisson=1.0, frictionAngle=math.radians(P["compaction_friction_deg"]), label="grains")
)
try:
    grain_body, body_to_grain, solid_volume = add_sphere_or_clump_grains(
        FIDELITY, G, RHO, grain_mat, P["clump_discretization"], offset=lo
    )
except Exception as exc:
    fail(f"building grains failed: {type(exc).__name__}: {exc}")

MASS_FLOOR = float(P.get("mass_floor_kg", 0.0))  # selective mass scaling, as with walls
n_scaled = 0
for b in grain_body:
    st = O.bodies[b].state
    if st.mass < MASS_FLOOR:
        st.inertia, st.mass, n_scaled = st.inertia * (MASS_FLOOR / st.mass), MASS_FLOOR, n_scaled + 1
DT_CAP = SAFETY * math.sqrt(min(O.bodies[b].state.mass for b in grain_body) / KN)
O.dt = DT_CAP
H0_BOX = float(hi[2] - lo[2])
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb()], verletDist=-0.1),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom()],
        [Ip2_FrictMat_FrictMat_FrictPhys(kn=MatchMaker(algo="val", val=KN), ks=MatchMaker(algo="val", val=KS))],
        [Law2_ScGeom_FrictPhys_CundallStrack()],
    ),
    PyRunner(command="cell_servo()", iterPeriod=int(P["servo_every"]), label="servoRunner"),
    NewtonIntegrator(damping=float(P.get("compaction_damping", P["damping"])), gravity=(0, 0, 0), label="newton"),
    GlobalStiffnessTimeStepper(timestepSafetyCoefficient=SAFETY, timeStepUpdateInterval=100, defaultDt=DT_CAP, maxDt=DT_CAP),
]
CHECK = int(P["check_every"])
# The cell's servo: each stress-controlled axis strains at the rate that corrects servo_gain of its
# stress error over one servo period, were the packing's modulus the contact modulus kn/d (a packing
# is softer, so it corrects less: no overshoot), within ±max_rate; the strain-controlled axis
# (shearing) strains at its own rate, and the lateral axes hold the rate their corrections add up to
# (integral gain 0.1 x servo_integral_gain per call), so sigma3 does not lag the dilating sample. (Yade's PeriTriaxController read stresses 10-1000 x the
# Love-Weber average on these scenes and pinned the cell at 4 x the target pressure.)
MODULUS = KN / float(np.mean(G["diameters"]))
SERVO = {"target": np.full(3, PRESSURE), "stress_axes": (0, 1, 2), "max_rate": float(P["loose_strain_rate"]), "axial_rate": 0.0}
SERVO.update(integral=0.0, held=np.zeros(3), acc=[])


def cell_servo():
    full = -np.array(utils.getStress())
    SERVO["acc"].append(full)
    s = np.diag(full)
    period = int(P["servo_every"]) * O.dt
    rate = np.zeros(3)
    for a in SERVO["stress_axes"]:
        rate[a] = float(P["servo_gain"]) * (s[a] - SERVO["target"][a]) / (MODULUS * period)
        if SERVO["integral"]:  # shearing: the held rate accumulates the correction (a steady lateral strain rate)
            SERVO["held"][a] = float(
                np.clip(SERVO["held"][a] + SERVO["integral"] * rate[a], -SERVO["max_rate"], SERVO["max_rate"])
            )
            rate[a] += SERVO["held"][a]
    rate = np.clip(rate, -SERVO["max_rate"], SERVO["max_rate"])
    if 2 not in SERVO["stress_axes"]:
        rate[2] = -SERVO["axial_rate"]
    O.cell.velGrad = Matrix3(float(rate[0]), 0, 0, 0, float(rate[1]), 0, 0, 0, float(rate[2]))


def stress():
    """Compressive stress tensor of the cell (Love-Weber, compression positive)."""
    s = -np.array(utils.getStress())
    if not np.all(np.isfinite(s)):
        fail("the cell stress is NaN: the time step or the strain rate is too large")
    return s


def contact_pairs():
    return {
        (min(body_to_grain[i.id1], body_to_grain[i.id2]), max(body_to_grain[i.id1], body_to_grain[i.id2]))
        for i in O.interactions
        if i.isReal and body_to_grain.get(i.id1) != body_to_grain.get(i.id2)
    }


def porosity():
    return 1.0 - float(solid_volume.sum()) / float(O.cell.volume)


def set_friction(deg):
    O.materials[grain_mat].frictionAngle = math.radians(deg)
    for i in O.interactions:
        if i.isReal and hasattr(i.phys, "tangensOfFrictionAngle"):
            i.phys.tangensOfFrictionAngle = math.tan(math.radians(deg))


def settle(stage):
    """Compress isotropically until the pressure is within pressure_tol and the packing is quiet."""
    compaction_rate = 2.0 * float(P["max_wall_speed"]) / H0_BOX
    while True:
        O.run(CHECK, True)
        s = stress()
        p = float(np.trace(s) / 3.0)
        z, _zm = coordination_numbers(contact_pairs(), N)
        if z >= float(P["loose_end_coordination"]):
            SERVO["max_rate"] = compaction_rate
        near = abs(p - PRESSURE) <= float(P["pressure_tol"]) * PRESSURE
        if near and utils.unbalancedForce() < float(P["unbalanced_force_tol"]):
            return s
        if O.iter > int(P["max_hydrostatic_steps"]):
            fail(
                f"{stage}: p = {p:.4g} Pa (target {PRESSURE:.4g}), unbalanced force {utils.unbalancedForce():.3g} after "
                f"{O.iter} steps (> max_hydrostatic_steps)"
            )
        if O.iter % (10 * CHECK) < CHECK:
            progress(f"{stage}: p = {p:.4g} Pa, porosity {porosity():.4f}, unbalanced force {utils.unbalancedForce():.3g}")


T_HYDRO = time.time()
PHASE[0] = "hydrostatic"
settle("frictionless compaction")
set_friction(float(P["friction_deg"]))
s_h = settle("with friction")
pairs_h = contact_pairs()
z_h, zm_h = coordination_numbers(pairs_h, N)
size_h = np.array(O.cell.size)
hydro = {
    "hydro_steps": O.iter,
    "hydro_pressure_walls_Pa": float(np.trace(s_h) / 3.0),
    "hydro_porosity": porosity(),
    "hydro_porosity_grain_volume": 1.0 - float(np.sum(G["volumes"])) / float(O.cell.volume),
    "hydro_height_m": float(size_h[2]),
    "hydro_width_m": float(0.5 * (size_h[0] + size_h[1])),
    "hydro_coordination": z_h,
    "hydro_mechanical_coordination": zm_h,
    "hydro_unbalanced_force": float(utils.unbalancedForce()),
    "hydro_wall_stress_Pa": np.diag(s_h).tolist(),
    "hydro_stress_tensor_Pa": s_h.tolist(),
    "hydro_wall_time_s": time.time() - T_HYDRO,
}
progress(f"consolidated: p = {hydro['hydro_pressure_walls_Pa']:.4g} Pa, porosity {hydro['hydro_porosity']:.4f}")

# ---------------------------------------------------------------- triaxial compression
PHASE[0] = "triaxial"
T_TRIAX = time.time()
newton.damping = float(P["damping"])
strain_rate = float(P["strain_rate"])
target_strain = float(P["max_axial_strain"])
SERVO.update(
    stress_axes=(0, 1), axial_rate=strain_rate, max_rate=10.0 * strain_rate, integral=0.1 * float(P["servo_integral_gain"])
)
H0, V0 = float(O.cell.size[2]), float(O.cell.volume)
record_every = int(P["record_every"])
if float(P.get("record_every_strain", 0.0)) > 0:
    record_every = max(1, int(round(float(P["record_every_strain"]) / (strain_rate * O.dt))))
keys = ("time_s", "step", "axial_strain", "volumetric_strain", "sigma1_Pa", "sigma3_Pa", "friction_angle_deg")
keys += ("coordination", "mechanical_coordination", "porosity", "unbalanced_force")
series = {k: [] for k in keys}
step0, t0 = O.iter, O.time
budget = 3.0 * target_strain / strain_rate
while True:
    SERVO["acc"] = []
    O.run(record_every, True)
    s = np.mean(SERVO["acc"], axis=0) if SERVO["acc"] else stress()  # averaged over the recording interval, as the walls'
    if not np.all(np.isfinite(s)):
        fail("the cell stress is NaN: the time step or the strain rate is too large")
    eps_a = (H0 - float(O.cell.size[2])) / H0
    sig1, sig3 = float(s[2, 2]), float(0.5 * (s[0, 0] + s[1, 1]))
    z, zm = coordination_numbers(contact_pairs(), N)
    for k, v in zip(
        keys,
        (
            O.time - t0,
            O.iter,
            eps_a,
            (V0 - float(O.cell.volume)) / V0,
            sig1,
            sig3,
            math.degrees(math.asin(max(-1.0, min(1.0, (sig1 - sig3) / (sig1 + sig3))))) if sig1 + sig3 > 0 else float("nan"),
            z,
            zm,
            porosity(),
            float(utils.unbalancedForce()),
        ),
    ):
        series[k].append(v)
    if len(series["step"]) % 20 == 0:
        progress(f"axial strain {100 * eps_a:.2f} %, friction angle {series['friction_angle_deg'][-1]:.2f} deg")
    if eps_a >= target_strain:
        break
    if O.time - t0 > budget:
        fail(f"triaxial compression reached only {100 * eps_a:.2f} % axial strain in {O.iter - step0} steps")

np.savez(os.path.join(WORKDIR, "series.npz"), **{k: np.asarray(v, float) for k, v in series.items()})
sig3_rel = np.abs(np.asarray(series["sigma3_Pa"]) - PRESSURE) / PRESSURE
out = {
    "status": "ok",
    "boundary": "periodic",
    "n_grains": N,
    "fidelity": FIDELITY,
    "dt_s": O.dt,
    "dt_critical_s": O.dt / SAFETY,
    "timestep_safety": SAFETY,
    **run_counts(step0, T_START, T_TRIAX, solid_volume, n_scaled, record_every),
    "sigma3_max_rel_error": float(sig3_rel.max()),
    "sigma3_mean_rel_error": float(sig3_rel.mean()),
    "sigma3_mean_Pa": float(np.mean(series["sigma3_Pa"])),
    **hydro,
}
write_result(out)
print("SHAPECLONE_DONE", flush=True)
