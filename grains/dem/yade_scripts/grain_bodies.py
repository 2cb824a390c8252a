"""Sphere and clump grains of a scene (Yade's Python; imported by the scene scripts)."""

import json
import os
import sys
import time

import numpy as np
from yade import O, Quaternion, Vector3, utils


def read_scene():
    """(WORKDIR, scene.json's parameters, scene.npz's arrays) of the scene named on the command line."""
    workdir = sys.argv[1]
    with open(os.path.join(workdir, "scene.json")) as fh:
        params = json.load(fh)
    return workdir, params, np.load(os.path.join(workdir, "scene.npz"))


def add_sphere_or_clump_grains(fidelity, G, rho, material, clump_discretization, offset=(0.0, 0.0, 0.0)):
    """Append each grain of scene.npz ``G`` as a volume-equivalent sphere ('spheres') or its clump
    ('clumps', 'clumps_inflated'), at its position minus ``offset``. A clump gets the grain's own
    mass (inertia scaled alike), so the fidelity ladder compares geometry, not mass.
    Returns (body id per grain, body id -> grain index, solid volume per grain)."""
    positions = np.asarray(G["positions"], float) - np.asarray(offset, float)
    quats, volumes, diameters = G["quaternions"], G["volumes"], G["diameters"]
    grain_body, body_to_grain = [], {}
    solid_volume = np.array(volumes, float)
    for g in range(len(positions)):
        if fidelity == "spheres":
            bid = O.bodies.append(utils.sphere(tuple(positions[g]), float(diameters[g]) / 2.0, material=material))
            members = [bid]
        else:
            offs = G["clump_offsets"]
            c_local = G["clump_centers"][offs[g] : offs[g + 1]]
            r = G["clump_radii"][offs[g] : offs[g + 1]]
            q = Quaternion(*[float(v) for v in quats[g]])
            spheres = [
                utils.sphere(tuple(Vector3(*positions[g]) + q * Vector3(*[float(x) for x in c])), float(rr), material=material)
                for c, rr in zip(c_local, r)
            ]
            if len(spheres) == 1:
                bid = O.bodies.append(spheres[0])
                members = [bid]
            else:
                bid, members = O.bodies.appendClumped(spheres, discretization=int(clump_discretization))
            b = O.bodies[bid]
            scale = rho * float(volumes[g]) / b.state.mass
            b.state.mass *= scale
            b.state.inertia = b.state.inertia * scale
            solid_volume[g] = float(G["clump_union_volumes"][g])
        grain_body.append(bid)
        for m in [bid, *members]:
            body_to_grain[m] = g
    return grain_body, body_to_grain, solid_volume


def coordination_numbers(pairs, n):
    """(Z, Zm) of ``n`` grains touching as the grain ``pairs`` say: Z = 2C/N, and Thornton's (2000)
    mechanical coordination, rattlers excluded, Zm = (2C - N1)/(N - N0 - N1) with N0 and N1 the
    grains touching no grain or one."""
    count = np.zeros(n, int)
    for a, b in pairs:
        count[a] += 1
        count[b] += 1
    n0, n1 = int(np.sum(count == 0)), int(np.sum(count == 1))
    zm = (2.0 * len(pairs) - n1) / (n - n0 - n1) if n - n0 - n1 > 0 else 0.0
    return 2.0 * len(pairs) / n, zm


def run_counts(step0, t_start, t_triax, solid_volume, n_scaled, record_every):
    """The cost and size figures every scene's result.json carries (steps, wall times, bodies, threads)."""
    return {
        "triaxial_steps": O.iter - step0,
        "total_steps": O.iter,
        "wall_time_s": time.time() - t_start,
        "triaxial_wall_time_s": time.time() - t_triax,
        "solid_volume_m3": float(np.sum(solid_volume)),
        "n_bodies": len(O.bodies),
        "mass_scaled_grains": n_scaled,
        "record_every_steps": record_every,
        "threads": O.numThreads,
    }
