"""Per-grain time of each descriptor (median over grains), single process.

Grains: the bundled snow.tif through XRCTSource (native resolution: mesh + SDF at the voxel
spacing), and the same grains re-meshed from a 45³ level set. Also the polisher's case: wadell_roundness
on the 506-node / 1008-face embryo mesh (mesh path), and trimesh's ball-measure mean curvature
(the library alternative to our curvature kernel) on the same mesh.
Run: nice .venv/bin/python benchmarks/descriptor_speed.py [n_grains]
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from grains.descriptors.convexity import Convexity
from grains.descriptors.diameters import Diameters
from grains.descriptors.principal import EquivalentEllipsoid, PrincipalLengths
from grains.descriptors.radii import NodeRadii
from grains.descriptors.roundness import WadellRoundness, wadell_roundness
from grains.descriptors.star import StarShapedness
from grains.descriptors.volume_surface import VolumeSurface
from grains.geometry.sphere_mesh import sphere_mesh
from grains.sources.xrct import XRCTSource
from shapeclone import provenance
from shapeclone.shape import Shape

DESCRIPTORS = [
    PrincipalLengths,
    EquivalentEllipsoid,
    VolumeSurface,
    Diameters,
    Convexity,
    StarShapedness,
    WadellRoundness,
    NodeRadii,
]


def fresh(shape: Shape) -> Shape:
    """Same geometry, empty caches (a new trimesh object too: trimesh caches area, normals and mass
    properties on the mesh), so each descriptor pays for what it derives itself."""
    mesh = trimesh.Trimesh(np.array(shape.mesh.vertices), np.array(shape.mesh.faces), process=False, validate=False)
    return Shape(mesh=mesh, levelset=shape.levelset if shape.has_levelset else None, validate=False)


def time_descriptors(shapes: list[Shape]) -> tuple[dict[str, float], dict[str, float]]:
    """(median wall ms, median CPU ms of this thread) per descriptor. The CPU time is the figure
    to compare across runs on this shared 2-core machine: it does not count time waiting for a
    core (other jobs inflate wall time by up to 2x here)."""
    wall, cpu = {}, {}
    for D in DESCRIPTORS:
        d = D()
        ts, cs = [], []
        for s in shapes:
            s = fresh(s)
            _ = s.principal_frame  # mass properties are shared by all descriptors; not timed
            c = time.thread_time()
            t = time.perf_counter()
            d.compute(s)
            ts.append(time.perf_counter() - t)
            cs.append(time.thread_time() - c)
        wall[D.__name__] = 1e3 * float(np.median(ts))
        cpu[D.__name__] = 1e3 * float(np.median(cs))
    return wall, cpu


def time_together(shapes: list[Shape]) -> dict[str, float]:
    """Median CPU ms per grain of every descriptor but NodeRadii computed on one shape, as
    `extract` and the clone quality control use them (shared cached quantities paid once), without
    and with the mass properties (principal frame) they all start from."""
    descriptors = [D() for D in DESCRIPTORS if D is not NodeRadii]
    alone, with_frame = [], []
    for s in shapes:
        s = fresh(s)
        c0 = time.thread_time()
        _ = s.principal_frame
        c1 = time.thread_time()
        for d in descriptors:
            d.compute(s)
        c2 = time.thread_time()
        alone.append(c2 - c1)
        with_frame.append(c2 - c0)
    return {"together": 1e3 * float(np.median(alone)), "together_with_mass_properties": 1e3 * float(np.median(with_frame))}


def warm_up(shape: Shape) -> float:
    """Seconds the first descriptor pass takes in a fresh process (numba kernels loaded from their
    on-disk cache, or compiled on the very first run)."""
    t = time.perf_counter()
    for D in DESCRIPTORS:
        D().compute(fresh(shape))
    return time.perf_counter() - t


def main(n_grains: int = 30) -> dict:
    pop = XRCTSource().load()
    native = pop.shapes[:n_grains]
    at45 = [Shape(levelset=s.with_levelset(45).levelset) for s in native]
    first_pass_s = warm_up(at45[0])
    together = {r: time_together(g) for r, g in (("native", native), ("45", at45))}
    timed = {"native": time_descriptors(native), "45": time_descriptors(at45)}
    res = {r: w for r, (w, _c) in timed.items()}
    cpu = {r: c for r, (_w, c) in timed.items()}
    sm = sphere_mesh()
    embryo = Shape(mesh=trimesh.Trimesh(sm.directions * np.array([1.6, 1.2, 1.0]), sm.faces), validate=False)
    ts = []
    for _ in range(50):
        e = Shape(mesh=embryo.mesh.copy(), validate=False)
        t = time.perf_counter()
        wadell_roundness(e)
        ts.append(time.perf_counter() - t)
    t = time.perf_counter()
    trimesh.curvature.discrete_mean_curvature_measure(embryo.mesh, embryo.mesh.vertices, 0.2)
    trimesh_ms = 1e3 * (time.perf_counter() - t)
    faces = {
        "native": float(np.median([len(s.mesh.faces) for s in native])),
        "45": float(np.median([len(s.mesh.faces) for s in at45])),
    }
    print(f"{'descriptor':22s} {'native ms':>10s} {'45^3 ms':>10s} {'45^3 CPU ms':>12s}")
    for k in res["native"]:
        print(f"{k:22s} {res['native'][k]:10.2f} {res['45'][k]:10.2f} {cpu['45'][k]:12.2f}")
    total = {r: sum(v for k, v in cpu[r].items() if k != "NodeRadii") for r in cpu}
    print(
        f"{'all but NodeRadii':22s} {sum(v for k, v in res['native'].items() if k != 'NodeRadii'):10.2f} "
        f"{sum(v for k, v in res['45'].items() if k != 'NodeRadii'):10.2f} {total['45']:12.2f}"
    )
    for key in ("together", "together_with_mass_properties"):
        print(
            f"{'all but NodeRadii, ' + key.replace('_', ' '):22s} {'':10s} {'':10s} {together['45'][key]:12.2f}   (native CPU {together['native'][key]:.2f})"
        )
    print(f"first descriptor pass in this process (numba kernels loaded or compiled): {first_pass_s:.2f} s")
    print(f"median faces: native {faces['native']:.0f}, 45^3 {faces['45']:.0f}")
    print(
        f"wadell_roundness on the 1008-face embryo mesh: {1e3 * np.median(ts):.2f} ms; trimesh mean-curvature measure: {trimesh_ms:.1f} ms"
    )
    flat = {f"ms_per_grain_{k}_{r}": v for r, d in res.items() for k, v in d.items()}
    flat.update({f"cpu_ms_per_grain_{k}_{r}": v for r, d in cpu.items() for k, v in d.items()})
    flat.update({f"cpu_ms_per_grain_all_but_radii_{r}": v for r, v in total.items()})
    flat.update({f"cpu_ms_per_grain_all_but_radii_{k}_{r}": v for r, d in together.items() for k, v in d.items()})
    flat["s_first_descriptor_pass_in_process"] = first_pass_s
    flat["load_avg_1min"] = os.getloadavg()[0]
    flat.update(
        {
            "ms_wadell_roundness_embryo_1008_faces": 1e3 * float(np.median(ts)),
            "ms_trimesh_mean_curvature_measure_embryo": trimesh_ms,
            "faces_median_native": faces["native"],
            "faces_median_45": faces["45"],
            "config_n_grains": len(native),
            "config_scan": "grains/data/snow/snow.tif",
            **{f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()},
            **{f"version_{k}": v for k, v in provenance.versions().items()},
        }
    )
    out = Path(__file__).resolve().parent / "results" / "descriptor_speed.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(flat, indent=2))
    return flat


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
