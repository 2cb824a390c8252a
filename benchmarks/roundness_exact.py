"""3-D Wadell roundness of the shapes whose value is known (exact signed-distance level sets at
48 and 96 points across 2.6 half-widths of the largest half-width), the table of docs/descriptors.md,
and the same shapes through the parents' route (a 64-point marching-cubes mesh re-gridded at 45³),
the sharp ones also as exact meshes (trimesh's box and 256-section cylinder, two poses) at 45³.
Run: nice .venv/bin/python benchmarks/roundness_exact.py [--no-route]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from analytic_sdf import on_grid  # noqa: E402
from test_roundness_exact import EXACT_MESHES, ROUTES, SHAPES, turned  # noqa: E402

from grains.descriptors.roundness import wadell_roundness  # noqa: E402
from shapeclone import provenance  # noqa: E402
from shapeclone.shape import Shape  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-route", action="store_true", help="skip the mesh -> 45³ route (its exact SDFs take a minute)")
    args = ap.parse_args()
    flat: dict[str, object] = {}
    print("| shape | n = 48 | n = 96 | exact | 64-point mesh -> 45³ | exact mesh -> 45³, two poses |\n|---|---|---|---|---|---|")
    for name, (sdf, half_width, exact) in SHAPES.items():
        key = name.replace(" ", "").replace(",", "_").replace("=", "").replace(".", "p")
        row = [wadell_roundness(on_grid(sdf, n, half_width)[0]) for n in (48, 96)]
        route = None
        if name in ROUTES and not args.no_route:
            route = wadell_roundness(Shape(mesh=on_grid(sdf, 64, half_width)[0].mesh, validate=False).on_grid(45, 2))
            flat[f"roundness_{key}_mesh64_grid45"] = route
        poses = []
        if name in EXACT_MESHES and not args.no_route:
            for k, angles in enumerate(([0.0, 0.0, 0.0], [0.3, -0.7, 1.1])):
                poses.append(wadell_roundness(Shape(mesh=turned(EXACT_MESHES[name](), angles), validate=False)))
                flat[f"roundness_{key}_exactmesh_grid45_pose{k}"] = poses[-1]
        flat |= {f"roundness_{key}_n48": row[0], f"roundness_{key}_n96": row[1], f"roundness_{key}_exact": exact}
        cells = ["" if route is None else f"{route:.3f}", " / ".join(f"{v:.3f}" for v in poses)]
        print(f"| {name} | {row[0]:.3f} | {row[1]:.3f} | {exact:g} | {cells[0]} | {cells[1]} |", flush=True)
    flat |= {f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()}
    flat |= {f"version_{k}": v for k, v in provenance.versions().items()}
    out = Path(__file__).parent / "results" / "roundness_exact.json"
    out.write_text(json.dumps(flat, indent=2, default=str) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
