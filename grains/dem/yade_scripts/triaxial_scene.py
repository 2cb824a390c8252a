# Run by Yade (its own Python 3.11, numpy but no h5py):  yade -j1 -n -x triaxial_scene.py WORKDIR
#
# Reads WORKDIR/scene.json (parameters) and WORKDIR/scene.npz (grains), builds the grains as
# spheres, clumps or level-set bodies inside six servo-controlled plane Walls, runs
#   1. hydrostatic compression to the confining pressure (stop: pressure within tolerance AND a
#      porosity plateau; plus a quiet unbalanced force for sphere/clump scenes),
#   2. triaxial compression at constant lateral stress to the target axial strain,
# and writes WORKDIR/result.json (scalars, status) and WORKDIR/series.npz (time series).
# Health checks (a PyRunner, every `check_every` steps or fewer, so that no wall moves more than a
# quarter of the smallest diameter between two): NaN, the box inverting or grains outside the
# walls (with the cause: time step or wall speed), overlap > a fraction of a diameter,
# kinetic-energy blow-up (translational + rotational); the time step is recomputed there from the
# contact stiffness (grains/dem/health.py). On failure it writes result.json with status "failed",
# the phase, the step and the reason, saves the scene to WORKDIR/failed_state.yade.gz and exits 3.
import json
import math
import os
import sys
import time

import numpy as np
from yade import *  # noqa: F401,F403  (O, Wall, FrictMat, engines, ...)
from yade import utils

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))  # grains/dem: health.py (numpy only)
import health  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))  # yade_scripts: grain_bodies.py
from grain_bodies import add_sphere_or_clump_grains, coordination_numbers, read_scene, run_counts  # noqa: E402

WORKDIR, P, G = read_scene()

FIDELITY = P["fidelity"]
N = int(len(G["positions"]))
RHO = float(P["density"])
KN = float(P["kn"])
KS = float(P["ks"])
PRESSURE = float(P["confining_pressure"])
T_START = time.time()
PHASE = ["setup"]
# wall time spent in this script's own Python between O.run() calls (health checks, records), by
# kind: with O.timingEnabled (scene "profile") the engines' own times are reported too
PY_TIME = {"health_check_s": 0.0, "record_s": 0.0, "hydro_check_s": 0.0}


def write_result(payload):
    with open(os.path.join(WORKDIR, "result.json"), "w") as fh:
        json.dump(payload, fh, indent=1, default=float)


def fail(reason, step=None):
    try:
        write_trace()
    except NameError:  # failed before the servo was defined
        pass
    state = os.path.join(WORKDIR, "failed_state.yade.gz")
    try:
        O.save(state)
    except Exception as exc:  # a broken scene may not serialise; say so
        state = ""
        reason += f" (state not saved: {exc})"
    write_result(
        {
            "status": "failed",
            "phase": PHASE[0],
            "step": int(O.iter if step is None else step),
            "reason": reason,
            "state_file": state,
            "wall_time_s": time.time() - T_START,
        }
    )
    print(f"SHAPECLONE_FAILED phase={PHASE[0]} step={O.iter} reason={reason}", flush=True)
    sys.stdout.flush()
    os._exit(3)


# ---------------------------------------------------------------- materials, grains, walls
grain_mat = O.materials.append(
    FrictMat(density=RHO, young=1.0, poisson=1.0, frictionAngle=math.radians(P["compaction_friction_deg"]), label="grains")
)
wall_mat = O.materials.append(FrictMat(density=RHO, young=1.0, poisson=1.0, frictionAngle=0.0, label="walls"))

positions = G["positions"]
quats = G["quaternions"]  # (w, x, y, z)
volumes = G["volumes"]
diameters = G["diameters"]  # volume-equivalent diameters
grain_body = []  # body id of each grain (the clump body for clumps)
body_to_grain = {}  # any body id (clump members included) -> grain index
solid_volume = np.array(volumes, float)

try:
    if FIDELITY in ("spheres", "clumps", "clumps_inflated"):
        grain_body, body_to_grain, solid_volume = add_sphere_or_clump_grains(
            FIDELITY, G, RHO, grain_mat, P["clump_discretization"]
        )
    elif FIDELITY == "levelset":
        offs = G["ls_offsets"]
        for g in range(N):
            shape = tuple(int(v) for v in G["ls_shapes"][g])
            vals = G["ls_values"][offs[g] : offs[g + 1]].reshape(shape)
            grid = RegularGrid(
                min=Vector3(*[float(v) for v in G["ls_origins"][g]]), nGP=Vector3i(*shape), spacing=float(G["ls_spacings"][g])
            )
            b = levelSetBody(
                grid=grid,
                distField=vals.tolist(),
                nSurfNodes=int(P["surface_nodes"]),
                nodesPath=2,
                center=tuple(positions[g]),
                orientation=Quaternion(*[float(v) for v in quats[g]]),
                material=grain_mat,
            )
            vol_yade = b.shape.volume()
            solid_volume[g] = vol_yade
            rel = abs(vol_yade - float(volumes[g])) / float(volumes[g])
            if not (rel <= P["levelset_volume_tolerance"]):
                fail(
                    f"grain {g}: Yade's level-set volume {vol_yade:.6g} differs from the project's {float(volumes[g]):.6g} "
                    f"by {100 * rel:.2f}% (> {100 * P['levelset_volume_tolerance']:.1f}%): invalid or too coarse level set"
                )
            n_nodes = len(b.shape.surfNodes)
            if n_nodes < 0.9 * int(P["surface_nodes"]):
                fail(f"grain {g}: ray tracing gave {n_nodes} surface nodes of {P['surface_nodes']} asked for: invalid level set")
            # Yade 2023.02a reports the level-set centroid biased by +spacing/2 on each axis (its
            # cell-centred integration; measured on a centred sphere), so compare against that.
            h = float(G["ls_spacings"][g])
            centre_off = np.linalg.norm(np.array(b.shape.center()) - 0.5 * h * np.ones(3))
            if centre_off > 0.05 * float(diameters[g]):
                fail(
                    f"grain {g}: level-set centroid is {centre_off:.3g} from its local origin: the grid must be in the principal frame"
                )
            bid = O.bodies.append(b)
            grain_body.append(bid)
            body_to_grain[bid] = g
    else:
        fail(f"unknown fidelity {FIDELITY!r}")
except SystemExit:
    raise
except Exception as exc:
    fail(f"building grains failed: {type(exc).__name__}: {exc}")

lo = np.array(P["box_min"], float)
hi = np.array(P["box_max"], float)
walls = {}
for axis in range(3):
    walls[(axis, 0)] = O.bodies.append(utils.wall(float(lo[axis]), axis=axis, sense=1, material=wall_mat))
    walls[(axis, 1)] = O.bodies.append(utils.wall(float(hi[axis]), axis=axis, sense=-1, material=wall_mat))
WALL_IDS = set(walls.values())

bounders = [Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]
geoms = [Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()]
if FIDELITY == "levelset":
    bounders = [Bo1_LevelSet_Aabb(), Bo1_Wall_Aabb()]
    geoms = [Ig2_LevelSet_LevelSet_ScGeom(), Ig2_Wall_LevelSet_ScGeom()]
O.engines = [
    ForceResetter(),
    InsertionSortCollider(bounders, verletDist=0 if FIDELITY == "levelset" else -0.1, label="collider"),
    InteractionLoop(
        geoms,
        [Ip2_FrictMat_FrictMat_FrictPhys(kn=MatchMaker(algo="val", val=KN), ks=MatchMaker(algo="val", val=KS))],
        [Law2_ScGeom_FrictPhys_CundallStrack(sphericalBodies=FIDELITY != "levelset")],
    ),
    # everything before shearing runs at the compaction damping, so a shearing damping shears the same packing
    NewtonIntegrator(damping=float(P.get("compaction_damping", P["damping"])), gravity=(0, 0, 0), label="newton"),
    # Python-side servo every servo_every steps (O.run() in small chunks costs ~40 ms per call)
    PyRunner(command="servo_hook()", iterPeriod=int(P["servo_every"]), label="servoRunner"),
    PyRunner(command="health_check()", iterPeriod=int(P["check_every"]), label="healthRunner"),
]
healthRunner = O.engines[-1]

# Selective mass scaling (density scaling of the lightest grains only): a grain lighter than
# mass_floor gets mass and inertia scaled up to it, so the smallest grain no longer sets the time
# step. Python reports the resulting largest per-grain inertial number (scene "inertial_number_max").
MASS_FLOOR = float(P.get("mass_floor_kg", 0.0))
n_scaled = 0
if MASS_FLOOR > 0:
    for b in grain_body:
        st = O.bodies[b].state
        if st.mass < MASS_FLOOR:
            f = MASS_FLOOR / st.mass
            st.mass = MASS_FLOOR
            st.inertia = st.inertia * f
            n_scaled += 1
masses = np.array([O.bodies[b].state.mass for b in grain_body])
if P.get("profile"):
    O.timingEnabled = True
SAFETY = float(P["timestep_safety"])
# stable step of the lightest grain held between two contacts: the cap while grains have few contacts
DT_CAP = math.sqrt(masses.min() / KN)
DT_STABLE = [DT_CAP]
O.dt = SAFETY * DT_CAP


# ---------------------------------------------------------------- measurements
def box():
    lo_now = np.array([O.bodies[walls[(a, 0)]].state.pos[a] for a in range(3)])
    hi_now = np.array([O.bodies[walls[(a, 1)]].state.pos[a] for a in range(3)])
    return lo_now, hi_now


def wall_stresses():
    """Compressive normal stress on each axis (mean of the two opposite walls)."""
    lo_now, hi_now = box()
    L = hi_now - lo_now
    area = np.array([L[1] * L[2], L[0] * L[2], L[0] * L[1]])
    s = np.zeros(3)
    for a in range(3):
        f0 = O.forces.f(walls[(a, 0)])[a]  # force on the min wall points towards -axis when pushed
        f1 = O.forces.f(walls[(a, 1)])[a]
        s[a] = 0.5 * (-f0 + f1) / area[a]
    return s, L


def porosity(L):
    return 1.0 - solid_volume.sum() / float(np.prod(L))


def grain_contacts():
    """(grain_i, grain_j, force on j (3,), branch i->j (3,), overlap) for each real grain-grain contact."""
    out = []
    for i in O.interactions:
        if not i.isReal:
            continue
        if i.id1 in WALL_IDS or i.id2 in WALL_IDS:
            continue
        g1, g2 = body_to_grain.get(i.id1), body_to_grain.get(i.id2)
        if g1 is None or g2 is None or g1 == g2:
            continue
        out.append((g1, g2, i.phys.normalForce + i.phys.shearForce, i.geom.penetrationDepth))
    return out


def coordination(contacts):
    return coordination_numbers({(min(a, b), max(a, b)) for a, b, _f, _d in contacts}, N)[0]


def mechanical_coordination(contacts):
    """Thornton's (2000) mechanical coordination, rattlers excluded (grain_bodies.coordination_numbers)."""
    return coordination_numbers({(min(a, b), max(a, b)) for a, b, _f, _d in contacts}, N)[1]


def love_stress(L):
    """Average stress of the sample, compression positive: -(1/V) sum over grains and their
    contacts (walls included) of f_on_grain (x) (contact point - grain centre); for grains in
    equilibrium this equals the boundary traction average (Love-Weber)."""
    sigma = np.zeros((3, 3))
    for i in O.interactions:
        if not i.isReal:
            continue
        f2 = np.array(i.phys.normalForce + i.phys.shearForce)  # force on id2 (id1 gets -f2)
        c = np.array(i.geom.contactPoint)
        for bid, f in ((i.id1, -f2), (i.id2, f2)):
            g = body_to_grain.get(bid)
            if g is None:
                continue
            sigma -= np.outer(f, c - np.array(O.bodies[grain_body[g]].state.pos))
    return 0.5 * (sigma + sigma.T) / float(np.prod(L))


def kinetic_energy_parts():
    """Translational and rotational kinetic energy of the grains (clump members carry no mass of their own)."""
    states = [O.bodies[b].state for b in grain_body]
    m = np.array([st.mass for st in states])
    v = np.array([tuple(st.vel) for st in states])
    inertia = np.array([tuple(st.inertia) for st in states])
    w = np.array([tuple(st.ori.conjugate() * st.angVel) for st in states])
    return health.kinetic_energies(m, v, inertia, w)


def kinetic_energy():
    return sum(kinetic_energy_parts())


def update_time_step():
    """O.dt = timestep_safety x the stable step of the current contacts (health.body_critical_time_steps,
    rotations included, about each grain's centre of mass), at most DT_CAP x safety, growing by at most 20 %."""
    index = {b: k for k, b in enumerate(grain_body)}
    ends, normals, branches = [], [], []
    for i in O.interactions:
        if not i.isReal:
            continue
        n, c = tuple(i.geom.normal), tuple(i.geom.contactPoint)
        for bid in (i.id1, i.id2):
            g = body_to_grain.get(bid)
            if g is not None:
                ends.append(index[grain_body[g]])
                normals.append(n)
                branches.append(c)
    dt_cap = DT_CAP
    if ends:
        states = [O.bodies[b].state for b in grain_body]
        pos = np.array([tuple(st.pos) for st in states])
        rot = np.array([[tuple(st.ori.toRotationMatrix().row(r)) for r in range(3)] for st in states])
        ends = np.array(ends)
        m = np.array([st.mass for st in states])
        inertia = np.array([tuple(st.inertia) for st in states])
        dt_t, dt_r = health.body_critical_time_steps(
            m, inertia, rot, ends, np.array(normals), np.array(branches) - pos[ends], KN, KS
        )
        dt_cap = min(DT_CAP, float(dt_t.min()), float(dt_r.min()))
    DT_STABLE[0] = dt_cap
    O.dt = min(SAFETY * dt_cap, 1.2 * O.dt)


KE_PREV = [None]


def progress(note=""):
    """One line per health check in WORKDIR/progress.log (a long run is otherwise silent until it ends)."""
    with open(os.path.join(WORKDIR, "progress.log"), "a") as fh:
        fh.write(f"{time.time() - T_START:8.1f} s  {PHASE[0]:<11} step {O.iter:>8}  {note}\n")


def health_check():
    t_enter = time.time()
    try:
        update_time_step()
        return _health_check()
    finally:
        PY_TIME["health_check_s"] += time.time() - t_enter


def set_check_interval(wall_speed):
    """Health checks often enough that the fastest wall moves at most 1/4 of the smallest diameter between two."""
    healthRunner.iterPeriod = health.check_interval(int(P["check_every"]), SERVO_EVERY, wall_speed, O.dt, float(diameters.min()))


def escaped(lo_now, hi_now, note):
    wall_speed = max(abs(O.bodies[w].state.vel[a]) for (a, _s), w in walls.items())
    cause = health.escape_cause(O.dt, DT_STABLE[0], wall_speed, healthRunner.iterPeriod, float(diameters.min()), hi_now - lo_now)
    fail(f"{cause} ({note})")


def _health_check():
    lo_now, hi_now = box()
    L = hi_now - lo_now
    if (L <= 0).any():
        escaped(lo_now, hi_now, "box check")
    pos = np.array([O.bodies[b].state.pos for b in grain_body])
    vel = np.array([O.bodies[b].state.vel for b in grain_body])
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        bad = int(np.where(~np.isfinite(pos).all(axis=1) | ~np.isfinite(vel).all(axis=1))[0][0])
        fail(f"NaN position or velocity of grain {bad} (time step {O.dt:.3g} s = {O.dt / DT_STABLE[0]:.3g} x the stable step)")
    margin = 0.5 * diameters
    outside = np.where(((pos < lo_now - margin[:, None]) | (pos > hi_now + margin[:, None])).any(axis=1))[0]
    if len(outside):
        g = int(outside[0])
        escaped(
            lo_now,
            hi_now,
            f"{len(outside)} grains outside, grain {g} at {pos[g].round(6).tolist()}, box {lo_now.round(6).tolist()}..{hi_now.round(6).tolist()}",
        )
    worst, worst_pair = 0.0, None
    for g1, g2, _f, depth in grain_contacts():
        rel = depth / min(diameters[g1], diameters[g2])
        if rel > worst:
            worst, worst_pair = rel, (g1, g2)
    if worst > P["max_overlap_fraction"]:
        fail(
            f"overlap of grains {worst_pair} is {100 * worst:.1f}% of a diameter (> {100 * P['max_overlap_fraction']:.0f}%): "
            f"time step {O.dt:.3g} s ({O.dt / DT_STABLE[0]:.3g} x the stable step) or loading too fast for the stiffness"
        )
    ke_t, ke_r = kinetic_energy_parts()
    ke = ke_t + ke_r
    scale = PRESSURE * float(np.prod(L))  # work of the confining pressure on the whole sample
    parts = f"translational {ke_t:.3g} J + rotational {ke_r:.3g} J; time step {O.dt:.3g} s = {O.dt / DT_STABLE[0]:.3g} x the stable step"
    if not math.isfinite(ke) or ke > P["max_kinetic_energy_ratio"] * scale:
        fail(
            f"kinetic energy {ke:.3g} J exceeds {P['max_kinetic_energy_ratio']:g} x p*V = {P['max_kinetic_energy_ratio'] * scale:.3g} J (blow-up; {parts})"
        )
    if KE_PREV[0] is not None and ke > 1e-3 * scale and ke > 1e3 * max(KE_PREV[0], 1e-300):
        fail(
            f"kinetic energy grew {ke / KE_PREV[0]:.3g}-fold in {healthRunner.iterPeriod} steps to {ke:.3g} J (blow-up; {parts})"
        )
    KE_PREV[0] = ke
    return worst


# ---------------------------------------------------------------- servo walls
D_MEAN = float(np.mean(diameters))
# Wall speed cap per axis, proportional to that axis' initial length: one cap for all walls (the
# z value) closed the short lateral axes relatively faster than z, and a 1000-grain box of aspect 2
# ended as a 3.7-grain-wide column of aspect 10 before the grains touched.
_L0 = np.array(P["box_max"], float) - np.array(P["box_min"], float)
V_MAX_AXIS = float(P["max_wall_speed"]) * _L0 / _L0[2]
GAIN = float(P["servo_gain"])
SERVO_EVERY = int(P["servo_every"])


# Lateral walls during shearing: proportional + integral (velocity-increment) control. A purely
# proportional servo (wall velocity ~ force error) needs a standing error to keep a dilating
# sample's walls moving out: measured sigma3 = 148 kPa at 1 % strain and 166-178 kPa from 2 % on
# at a 100 kPa target (1000 clumps, I = 2.5e-3), and twice the gain made the walls oscillate. The
# integral term learns the wall velocity the dilation needs (it is the feed-forward of the
# lateral strain rate, estimated from the force error), so the proportional part only corrects
# noise; it is capped per servo period (rate limit) and in size (anti-windup) so it cannot pump.
KI = float(P.get("servo_integral_gain", 0.0))
KI_RATE = 0.0  # max change of the integral velocity per servo period [m/s]; set from the axial speed in the triaxial phase
V_INTEGRAL = {}  # wall id -> integral velocity (m/s, positive = outward), reset per phase
# Opt-in servo trace (scene "servo_trace"): one row per lateral servo call while shearing, written
# to WORKDIR/servo_trace.npz (also when the run fails): step, then per lateral wall (x-, x+, y-, y+)
# its compressive force, target force, real interactions, position, inward velocity set, integral.
TRACE = [] if P.get("servo_trace") else None
TRACE_COLUMNS = (
    ["step"]
    + [
        f"{w}_{q}"
        for w in ("x0", "x1", "y0", "y1")
        for q in ("force_N", "target_N", "contacts", "pos_m", "vel_in_m_s", "v_integral_out_m_s")
    ]
    + ["kinetic_energy_J", "max_grain_speed_m_s", "fastest_grain", "max_grain_overlap_over_d_mean"]
)


def write_trace():
    if TRACE is not None:
        np.savez(os.path.join(WORKDIR, "servo_trace.npz"), trace=np.asarray(TRACE, float), columns=np.array(TRACE_COLUMNS))


def servo(targets, axes_servo, axial_velocity=None, integral=False):
    """Set each wall's velocity: servo walls move by GAIN*(F_target - F)/k_eff per step (capped at
    V_MAX_AXIS), plus with `integral` the accumulated velocity KI * sum of those corrections;
    with axial_velocity, the z walls approach each other at that speed each."""
    lo_now, hi_now = box()
    L = hi_now - lo_now
    area = np.array([L[1] * L[2], L[0] * L[2], L[0] * L[1]])
    # only the walls' own interactions (a Python loop over all interactions cost ~10 ms per call
    # at 1000 clumps, i.e. most of the step time with a servo every 10 steps)
    n_wall_contacts = {w: sum(1 for i in O.interactions.withBody(w) if i.isReal) for w in WALL_IDS}
    row = [] if (TRACE is not None and integral) else None
    for a in range(3):
        for side in (0, 1):
            w = walls[(a, side)]
            inward = 1.0 if side == 0 else -1.0
            if a in axes_servo:
                f = O.forces.f(w)[a] * inward * -1.0  # compressive force on this wall (>= 0)
                k_eff = KN * max(n_wall_contacts[w], 1)
                step = GAIN * (f - targets[a] * area[a]) / k_eff  # > 0: too much force, move out
                v_out = step / (O.dt * SERVO_EVERY)  # outward velocity that holds for SERVO_EVERY steps
                if integral and KI > 0:
                    dv = KI * v_out
                    if KI_RATE > 0:
                        dv = max(-KI_RATE, min(KI_RATE, dv))
                    V_INTEGRAL[w] = max(-V_MAX_AXIS[a], min(V_MAX_AXIS[a], V_INTEGRAL.get(w, 0.0) + dv))
                    v_out += V_INTEGRAL[w]
                v = max(-V_MAX_AXIS[a], min(V_MAX_AXIS[a], -v_out))  # v > 0: inward
                O.bodies[w].state.vel = Vector3(*[inward * v if k == a else 0.0 for k in range(3)])
                if row is not None:
                    row += [f, targets[a] * area[a], n_wall_contacts[w], O.bodies[w].state.pos[a], v, V_INTEGRAL.get(w, 0.0)]
            elif axial_velocity is not None:
                O.bodies[w].state.vel = Vector3(*[inward * axial_velocity if k == a else 0.0 for k in range(3)])
    if row is not None:
        speeds = [O.bodies[b].state.vel.norm() for b in grain_body]
        fastest = int(np.argmax(speeds))
        deepest = max(
            [
                i.geom.penetrationDepth / D_MEAN
                for i in O.interactions
                if i.isReal and i.id1 not in WALL_IDS and i.id2 not in WALL_IDS
            ]
            or [0.0]
        )
        TRACE.append([O.iter] + row + [kinetic_energy(), speeds[fastest], fastest, deepest])


SERVO_STATE = {"targets": np.full(3, PRESSURE), "axes": (), "axial_velocity": None}


def servo_hook():
    lo_now, hi_now = box()
    if (hi_now - lo_now <= 0).any():  # walls crossing between two health checks
        escaped(lo_now, hi_now, "servo box check")
    if SERVO_STATE["axes"] or SERVO_STATE["axial_velocity"] is not None:
        servo(SERVO_STATE["targets"], SERVO_STATE["axes"], SERVO_STATE["axial_velocity"], SERVO_STATE.get("integral", False))
    if SERVO_STATE.get("accumulate"):
        # wall stresses averaged over each recording interval: instantaneous wall forces of
        # level-set (and loose) packings flicker as single contacts open and close
        SERVO_STATE["acc"].append(wall_stresses()[0])


# ---------------------------------------------------------------- phase 0: initial overlaps
PHASE[0] = "packing"
# Opt-in checkpoint of the hydrostatic end state (scene "hydro_state_save" / "hydro_state_load",
# paths): a loaded state skips packing and compaction and shears the same packing again, so a
# shearing experiment on a level-set sample costs its triaxial phase only (diagnostics, docs/dem.md).
RESUME = P.get("hydro_state_load")
if RESUME:
    O.load(RESUME)
    newton = next(e for e in O.engines if isinstance(e, NewtonIntegrator))
    healthRunner = next(e for e in O.engines if getattr(e, "label", "") == "healthRunner")
O.step()
update_time_step()
initial = grain_contacts() if not RESUME else []
if initial:
    worst = max(d / min(diameters[a], diameters[b]) for a, b, _f, d in initial)
    fail(
        f"{len(initial)} grain pairs overlap in the initial packing (worst {100 * worst:.2f}% of a diameter): the lattice spacing is too small"
    )

# Gravity-free mixing: every grain gets a random velocity (drawn in Python from the run's
# Generator) and the undamped gas of grains moves ~mixing_distance diameters inside the fixed box,
# so the lattice's order does not survive into the compacted packing (a compressed jittered
# lattice of similar grains otherwise keeps simple-cubic columns, porosity ~0.48).
mix_steps = int(P["mixing_steps"])
if mix_steps > 0 and not RESUME:
    newton.damping = 0.0
    for g, b in enumerate(grain_body):
        O.bodies[b].state.vel = Vector3(*[float(v) for v in G["mixing_velocities"][g]])
    done = 0
    while done < mix_steps:
        chunk = min(int(P["check_every"]), mix_steps - done)
        O.run(chunk, True)
        done += chunk
    for b in grain_body:
        O.bodies[b].state.vel = Vector3.Zero
        O.bodies[b].state.angVel = Vector3.Zero
    newton.damping = float(P.get("compaction_damping", P["damping"]))
KE_PREV[0] = None

# ---------------------------------------------------------------- phase 1a: loose compaction
# The random sequential packing starts at porosity ~0.95: servo walls would push a gas of grains
# for ~20 k steps at the compaction speed cap. Instead the whole gas is compressed affinely (every
# grain and wall gets the velocity -rate*(x - centre), so no grain is hit by a wall and neighbours
# approach at only rate*d) until the grains start to touch, then everything stops and the servo
# walls take over.
PHASE[0] = "loose compaction"
T_LOOSE = time.time()
MIX_STEPS_DONE = O.iter
LOOSE_RATE = float(P.get("loose_strain_rate", 0.0))
loose_steps = 0
if LOOSE_RATE > 0 and not RESUME:
    lo_now, hi_now = box()
    centre = 0.5 * (lo_now + hi_now)
    for b in grain_body:
        st = O.bodies[b].state
        st.vel = Vector3(*(-LOOSE_RATE * (np.array(st.pos) - centre)))
    for (a, _side), w in walls.items():
        O.bodies[w].state.vel = Vector3(
            *[-LOOSE_RATE * (O.bodies[w].state.pos[a] - centre[a]) if k == a else 0.0 for k in range(3)]
        )
    step0_loose = O.iter
    set_check_interval(LOOSE_RATE * float(np.max(hi_now - lo_now)))
    end_contacts = float(P["loose_end_coordination"]) * N / 2.0
    while True:
        O.run(max(10, int(P["check_every"]) // 4), True)
        update_time_step()
        s_loose, L_loose = wall_stresses()
        lo_now, hi_now = box()
        # grains touch (countReal counts wall and multi-sphere contacts too: a cheap upper bound),
        # a wall feels a tenth of the pressure, or the box would soon invert
        if (
            O.interactions.countReal() >= end_contacts
            or s_loose.max() > 0.1 * PRESSURE
            or np.any(L_loose < 0.2 * (np.array(P["box_max"]) - np.array(P["box_min"])))
        ):
            break
        if O.iter - step0_loose > int(P["max_hydrostatic_steps"]):
            fail("loose compaction never brought the grains into contact")
    health_check()
    for b in grain_body:
        O.bodies[b].state.vel = Vector3.Zero
        O.bodies[b].state.angVel = Vector3.Zero
    for w in walls.values():
        O.bodies[w].state.vel = Vector3.Zero
    loose_steps = O.iter - step0_loose
    progress(f"loose compaction done: porosity {porosity(box()[1] - box()[0]):.4f}")
KE_PREV[0] = None
T_LOOSE_END = time.time()

# ---------------------------------------------------------------- phase 1: hydrostatic
PHASE[0] = "hydrostatic"
set_check_interval(float(V_MAX_AXIS.max()))
T_HYDRO = time.time()
O.materials[grain_mat].frictionAngle = math.radians(P["compaction_friction_deg"])
newton.damping = float(P.get("compaction_damping", P["damping"]))
target = np.full(3, PRESSURE)
servo_every = int(P["servo_every"])
check_every = int(P["check_every"])
step_limit = int(P["max_hydrostatic_steps"])
window = int(P["plateau_window"])


def set_grain_friction(deg):
    """Friction of the grain material and of every existing grain-grain contact (an existing
    contact keeps the friction it was created with); walls stay frictionless."""
    O.materials[grain_mat].frictionAngle = math.radians(deg)
    for i in O.interactions:
        if i.isReal and hasattr(i.phys, "tangensOfFrictionAngle"):
            at_wall = i.id1 in WALL_IDS or i.id2 in WALL_IDS
            i.phys.tangensOfFrictionAngle = 0.0 if at_wall else math.tan(math.radians(deg))


def servo_to_pressure(plateau_tol, need_quiet, stage, pressure_tol):
    """Servo all six walls until the pressure is within tolerance, the porosity has plateaued
    (change < plateau_tol over `window` checks) and, if need_quiet, the unbalanced force is low."""
    poro_hist = []
    while O.iter < step_limit:
        SERVO_STATE.update(targets=target, axes=(0, 1, 2), axial_velocity=None)
        O.run(check_every, True)
        t_check = time.time()
        s, L = wall_stresses()
        poro_hist.append(porosity(L))
        p = float(s.mean())
        plateau = len(poro_hist) > window and abs(poro_hist[-1] - poro_hist[-1 - window]) < plateau_tol
        pressure_ok = abs(p - PRESSURE) <= pressure_tol * PRESSURE and np.all(np.abs(s - PRESSURE) <= 2 * pressure_tol * PRESSURE)
        quiet = (not need_quiet) or utils.unbalancedForce() < P["unbalanced_force_tol"]
        if len(poro_hist) % 10 == 0:
            progress(f"{stage}: p = {p:.4g} Pa, porosity {poro_hist[-1]:.4f}, unbalanced force {utils.unbalancedForce():.3g}")
        PY_TIME["hydro_check_s"] += time.time() - t_check
        if pressure_ok and plateau and quiet:
            return
    s, L = wall_stresses()
    fail(
        f"hydrostatic compression ({stage}) did not converge in {step_limit} steps: p = {s.mean():.4g} Pa (target {PRESSURE:.4g}), "
        f"porosity change over the last window {abs(poro_hist[-1] - poro_hist[-1 - min(len(poro_hist) - 1, window)]):.2g}, "
        f"unbalanced force {utils.unbalancedForce():.3g}; raise max_hydrostatic_steps or the pressure tolerance"
    )


quiet_needed = FIDELITY != "levelset"  # level-set packings never get quiet (docs/dem.md)
two_stage = float(P["compaction_friction_deg"]) != float(P["friction_deg"])
if RESUME:
    HYDRO_STEPS_COMPACTION = O.iter
elif two_stage:
    # 1. dense compaction at the compaction friction (0: frictionless). A frictionless packing
    # under servo walls creeps for tens of thousands of steps (measured at 1000 clumps: porosity
    # 0.3751 -> 0.3685 over 24 k steps, unbalanced force 0.03-0.13 throughout), so this stage
    # stops on the pressure and a coarser porosity plateau; 2. the friction is switched on and
    # the now frictional packing settles to a quiet state at the same pressure (fast).
    # (the servo walls trail a creeping frictionless packing at 97-98 % of the pressure for
    # 10-20 k steps, so this stage accepts 2.5x the tolerance; settling enforces the tolerance)
    servo_to_pressure(float(P["compaction_plateau_tol"]), False, "compaction", 2.5 * float(P["pressure_tol"]))
    HYDRO_STEPS_COMPACTION = O.iter
    set_grain_friction(float(P["friction_deg"]))
    servo_to_pressure(float(P["porosity_plateau_tol"]), quiet_needed, "settling", float(P["pressure_tol"]))
else:
    HYDRO_STEPS_COMPACTION = O.iter
    servo_to_pressure(float(P["porosity_plateau_tol"]), quiet_needed, "compaction", float(P["pressure_tol"]))

s_h, L_h = wall_stresses()
love_h = love_stress(L_h)
contacts_h = grain_contacts()
hydro = {
    "hydro_steps": O.iter,
    "hydro_pressure_walls_Pa": float(s_h.mean()),
    "hydro_porosity": porosity(L_h),
    # with the grains' own volumes (a clump's union of inscribed spheres is smaller than its grain)
    "hydro_porosity_grain_volume": 1.0 - float(np.sum(volumes)) / float(np.prod(L_h)),
    "hydro_height_m": float(L_h[2]),
    "hydro_width_m": float(0.5 * (L_h[0] + L_h[1])),
    "hydro_coordination": coordination(contacts_h),
    "hydro_mechanical_coordination": mechanical_coordination(contacts_h),
    "hydro_unbalanced_force": float(utils.unbalancedForce()),
    "hydro_wall_stress_Pa": s_h.tolist(),
    "hydro_stress_tensor_Pa": love_h.tolist(),
    "mixing_wall_time_s": T_LOOSE - T_START,
    "mixing_steps_done": MIX_STEPS_DONE,
    "hydro_wall_time_s": time.time() - T_HYDRO,
    "loose_steps": loose_steps,
    "loose_wall_time_s": T_LOOSE_END - T_LOOSE,
    "compaction_steps": HYDRO_STEPS_COMPACTION - MIX_STEPS_DONE - loose_steps,
    "settling_steps": O.iter - HYDRO_STEPS_COMPACTION,
}
if RESUME:
    with open(RESUME + ".json") as fh:
        hydro.update(
            {k: v for k, v in json.load(fh).items() if k.endswith("_steps") or k.endswith("wall_time_s") or k == "hydro_steps"}
        )
if P.get("hydro_state_save"):
    O.save(P["hydro_state_save"])
    with open(P["hydro_state_save"] + ".json", "w") as fh:
        json.dump(hydro, fh, default=float)
T_TRIAX = time.time()

# ---------------------------------------------------------------- phase 2: triaxial
PHASE[0] = "triaxial"
newton.damping = float(P["damping"])
set_check_interval(max(0.5 * float(P["strain_rate"]) * float(L_h[2]), float(V_MAX_AXIS.max())))
set_grain_friction(float(P["friction_deg"]))
H0 = float(L_h[2])
V0 = float(np.prod(L_h))
strain_rate = float(P["strain_rate"])
v_axial = 0.5 * strain_rate * H0
target_strain = float(P["max_axial_strain"])
record_every = int(P["record_every"])
if float(P.get("record_every_strain", 0.0)) > 0:
    # sample by strain, not steps: a 1000-grain run at a small time step would otherwise record
    # (and count contacts for) thousands of samples; keep a multiple of the servo period
    per_sample = float(P["record_every_strain"]) / (strain_rate * O.dt)
    record_every = max(int(P["servo_every"]), int(P["servo_every"]) * int(round(per_sample / int(P["servo_every"]))))
series = {
    k: []
    for k in (
        "time_s",
        "step",
        "axial_strain",
        "volumetric_strain",
        "sigma1_Pa",
        "sigma3_Pa",
        "friction_angle_deg",
        "coordination",
        "mechanical_coordination",
        "porosity",
        "unbalanced_force",
    )
}
triax_time_est = target_strain / strain_rate
SIGMA3_TOL = float(P.get("sigma3_tolerance", 1.0))
SIGMA3_FROM_STRAIN = float(P.get("sigma3_check_from_strain", 0.0))
# The guard tests the trailing mean of the last SIGMA3_WINDOW recorded samples (1: each sample).
# Level-set samples see short bursts (a one-node contact that sank deep between surface nodes
# lets go and the grains hit the walls, docs/dem.md): over a window as long as the one the peak
# is taken on, sigma3 is what the test says it is; a lagging servo is caught as before.
sample_strain = record_every * strain_rate * O.dt
SIGMA3_WINDOW = max(1, int(round(float(P.get("sigma3_check_window_strain", 0.0)) / sample_strain)))
V_INTEGRAL.clear()
# rate limit of the integral velocity: a fraction of the axial wall speed per servo period
KI_RATE = float(P.get("servo_integral_rate_limit", 0.0)) * v_axial
step0 = O.iter
t0 = O.time
while True:
    SERVO_STATE.update(targets=target, axes=(0, 1), axial_velocity=v_axial, accumulate=True, acc=[], integral=True)
    O.run(record_every, True)
    t_record = time.time()
    s, L = wall_stresses()
    if SERVO_STATE["acc"]:
        s = np.mean(SERVO_STATE["acc"], axis=0)
    eps_a = (H0 - L[2]) / H0
    sig1, sig3 = float(s[2]), float(0.5 * (s[0] + s[1]))
    series["time_s"].append(O.time - t0)
    series["step"].append(O.iter)
    series["axial_strain"].append(eps_a)
    series["volumetric_strain"].append((V0 - float(np.prod(L))) / V0)
    series["sigma1_Pa"].append(sig1)
    series["sigma3_Pa"].append(sig3)
    series["friction_angle_deg"].append(
        math.degrees(math.asin(max(-1.0, min(1.0, (sig1 - sig3) / (sig1 + sig3))))) if sig1 + sig3 > 0 else float("nan")
    )
    contacts = grain_contacts()
    series["coordination"].append(coordination(contacts))
    series["mechanical_coordination"].append(mechanical_coordination(contacts))
    series["porosity"].append(porosity(L))
    series["unbalanced_force"].append(float(utils.unbalancedForce()))
    PY_TIME["record_s"] += time.time() - t_record
    # sigma3 must be what the test says it is: a lagging lateral servo inflates sigma1 at the
    # peak while the friction angle (from the measured walls) hides it
    sig3_checked = float(np.mean(series["sigma3_Pa"][-SIGMA3_WINDOW:]))
    sig3_err = abs(sig3_checked - PRESSURE) / PRESSURE
    if eps_a >= SIGMA3_FROM_STRAIN and sig3_err > SIGMA3_TOL:
        over = f" (mean of the last {SIGMA3_WINDOW} samples)" if SIGMA3_WINDOW > 1 else ""
        fail(
            f"sigma3 = {sig3_checked:.4g} Pa{over} is {100 * sig3_err:.1f} % off the confining pressure {PRESSURE:.4g} Pa at axial strain "
            f"{100 * eps_a:.2f} % (> sigma3_tolerance {100 * SIGMA3_TOL:.1f} %): the lateral servo does not hold sigma3; "
            f"raise servo_integral_gain or lower inertial_number"
        )
    if len(series["step"]) % 20 == 0:
        progress(f"axial strain {100 * eps_a:.2f} %, friction angle {series['friction_angle_deg'][-1]:.2f} deg")
    if eps_a >= target_strain:
        break
    if O.time - t0 > 3 * triax_time_est + 1000 * O.dt:
        fail(f"triaxial compression reached only {100 * eps_a:.2f}% axial strain in {O.iter - step0} steps")

np.savez(os.path.join(WORKDIR, "series.npz"), **{k: np.asarray(v, float) for k, v in series.items()})
out = {
    "status": "ok",
    "n_grains": N,
    "fidelity": FIDELITY,
    "dt_s": O.dt,
    "dt_critical_s": DT_STABLE[0],
    "timestep_safety": SAFETY,
    **run_counts(step0, T_START, T_TRIAX, solid_volume, n_scaled, record_every),
}
sig3_rel = np.abs(np.asarray(series["sigma3_Pa"]) - PRESSURE) / PRESSURE
after = np.asarray(series["axial_strain"]) >= SIGMA3_FROM_STRAIN
# the trailing means the guard tested (equal to the samples when the window is one sample)
sig3_trailing = np.array(
    [np.mean(series["sigma3_Pa"][max(0, k + 1 - SIGMA3_WINDOW) : k + 1]) for k in range(len(series["sigma3_Pa"]))]
)
sig3_rel_windowed = np.abs(sig3_trailing - PRESSURE) / PRESSURE
out.update(
    {
        "sigma3_check_window_samples": SIGMA3_WINDOW,
        "sigma3_max_rel_error_windowed": float(sig3_rel_windowed[after].max()) if after.any() else float("nan"),
    }
)
out.update(
    {
        "sigma3_max_rel_error": float(sig3_rel[after].max()) if after.any() else float("nan"),
        "sigma3_mean_rel_error": float(sig3_rel[after].mean()) if after.any() else float("nan"),
        "sigma3_mean_Pa": float(np.mean(series["sigma3_Pa"])),
    }
)
out.update(hydro)
out.update(PY_TIME)
if P.get("profile"):
    out["engine_time_s"] = {(e.label or type(e).__name__): e.execTime * 1e-9 for e in O.engines}
write_trace()
write_result(out)
print("SHAPECLONE_DONE", flush=True)
