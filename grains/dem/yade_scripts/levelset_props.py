# Run by Yade:  yade -j1 -n -x levelset_props.py WORKDIR
# Builds one LevelSet body from WORKDIR/levelset.npz (values, origin, spacing, surface_nodes) at
# unit density and writes its volume, principal inertia, centroid and surface-node count to
# WORKDIR/result.json; series.npz is empty. Used to check Yade sees the grain the project computed.
import json
import os
import sys

import numpy as np
from yade import *  # noqa: F401,F403

WORKDIR = sys.argv[1]
z = np.load(os.path.join(WORKDIR, "levelset.npz"))
values = z["values"].astype(float)
grid = RegularGrid(
    min=Vector3(*[float(v) for v in z["origin"]]), nGP=Vector3i(*[int(n) for n in values.shape]), spacing=float(z["spacing"])
)
mat = O.materials.append(FrictMat(density=1.0))
b = levelSetBody(grid=grid, distField=values.tolist(), nSurfNodes=int(z["surface_nodes"]), nodesPath=2, material=mat)
out = {
    "status": "ok",
    "volume": b.shape.volume(),
    "mass": b.state.mass,
    "inertia": list(b.state.inertia),
    "centroid": list(b.shape.center()),
    "surface_nodes": len(b.shape.surfNodes),
}
with open(os.path.join(WORKDIR, "result.json"), "w") as fh:
    json.dump(out, fh)
np.savez(os.path.join(WORKDIR, "series.npz"))
