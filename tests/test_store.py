"""The HDF5 store: round trip, and a writer killed with SIGKILL loses no committed shape."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import trimesh

from shapeclone import Shape
from shapeclone.errors import InputError
from shapeclone.io.store import StoreWriter, read_config, read_shapes, store_dna


def _shape(i: int) -> Shape:
    return Shape(
        mesh=trimesh.creation.icosphere(2, radius=1.0 + 0.1 * i),
        levelset_resolution=16,
        meta={
            "id": f"s{i:03d}",
            "seed": {"entropy": 7, "spawn_key": [i]},
            "descriptors": {"volume": 1.0 + i},
            "targets": {"roundness": 0.5},
            "vectors": {"node_radii": np.arange(5.0) + i},
        },
    )


def test_round_trip(tmp_path):
    path = tmp_path / "s.h5"
    shapes = [_shape(i) for i in range(4)]
    with StoreWriter(path, config_text="seed: 3\n", length_unit="mm", attrs={"units": {"volume": "L^3"}}) as w:
        for s in shapes:
            w.append(s)
    assert not (tmp_path / "s.h5.parts").exists()
    back = read_shapes(path)
    assert [s.meta["id"] for s in back] == ["s000", "s001", "s002", "s003"]
    for a, b in zip(shapes, back):
        assert np.array_equal(a.levelset.values, b.levelset.values)
        assert np.allclose(a.levelset.origin, b.levelset.origin) and a.levelset.spacing == b.levelset.spacing
        assert np.allclose(a.mesh.vertices, b.mesh.vertices)
        assert b.meta["seed"] == {"entropy": 7, "spawn_key": [a.meta["seed"]["spawn_key"][0]]}
        assert b.meta["targets"] == {"roundness": 0.5}
        assert np.array_equal(b.meta["vectors"]["node_radii"], a.meta["vectors"]["node_radii"])
        assert abs(b.volume - a.volume) < 1e-9
    assert read_config(path) == "seed: 3\n"
    dna = store_dna(path)
    assert np.allclose(dna["volume"], [1, 2, 3, 4])
    assert dna.units["volume"] == "L^3"


def test_existing_store_is_not_overwritten(tmp_path):
    path = tmp_path / "s.h5"
    with StoreWriter(path) as w:
        w.append(_shape(0))
    with pytest.raises(InputError, match="already exists"):
        StoreWriter(path)
    assert len(read_shapes(path)) == 1


def test_not_a_store_is_a_clear_error(tmp_path):
    import h5py

    with h5py.File(tmp_path / "x.h5", "w") as f:
        f["a"] = 1
    with pytest.raises(InputError, match="not a shapeclone store"):
        read_shapes(tmp_path / "x.h5")
    with pytest.raises(InputError, match="no such store"):
        read_shapes(tmp_path / "missing.h5")


WRITER = textwrap.dedent("""
    import sys, time, trimesh, numpy as np
    from shapeclone import Shape
    from shapeclone.io.store import StoreWriter
    w = StoreWriter(sys.argv[1])
    for i in range(100000):
        s = Shape(mesh=trimesh.creation.icosphere(2, radius=1.0 + 0.01 * i), levelset_resolution=12, meta={"id": f"s{i:05d}"})
        w.append(s)
        print(i, flush=True)   # printed only once append() returned: the shape is committed
""")


@pytest.mark.slow
def test_sigkill_mid_run_keeps_every_committed_shape(tmp_path):
    path = tmp_path / "killed.h5"
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True)
    committed = []
    deadline = time.time() + 120
    while len(committed) < 15 and time.time() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        committed.append(int(line))
    os.kill(proc.pid, signal.SIGKILL)  # mid-run, most likely inside the next append
    proc.wait()
    proc.stdout.close()
    assert len(committed) >= 15
    shapes = read_shapes(path)
    ids = [s.meta["id"] for s in shapes]
    for i in committed:
        assert f"s{i:05d}" in ids
    for s in shapes:  # intact: every level set and mesh reads back and is closed
        i = int(s.meta["id"][1:])
        assert s.mesh.is_watertight
        assert abs(s.volume - 4 / 3 * np.pi * (1 + 0.01 * i) ** 3) < 0.05 * s.volume
        assert s.levelset.shape == (12, 12, 12)


def test_a_damaged_compacted_store_is_refused_by_its_checksum_before_hdf5_reads_it(tmp_path):
    """libhdf5 can loop for ever on some damaged metadata (benchmarks/fuzz_loaders.py found one):
    a compacted store carries its SHA-256, checked before h5py opens it."""
    import subprocess
    import sys

    from shapeclone.io.store import StoreWriter, checksum_path, file_digest, read_shapes

    path = tmp_path / "s.h5"
    with StoreWriter(path) as w:
        w.append(Shape.from_levelset(np.linspace(-1, 1, 8**3).reshape(8, 8, 8) - 0.5), index=0)
    side = checksum_path(path)
    assert side.read_text().split() == [file_digest(path), "s.h5"]
    assert len(read_shapes(path)) == 1
    data = bytearray(path.read_bytes())
    data[1024:1088] = bytes(b ^ 0xFF for b in data[1024:1088])  # inside HDF5's metadata
    path.write_bytes(bytes(data))
    code = f"from shapeclone.io.store import read_shapes; read_shapes({str(path)!r})"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "do not match its checksum s.h5.sha256" in proc.stderr
