"""The shape store: many shapes in HDF5, safe against a killed writer.

Layout (documented in docs/store.md). A store is a file ``NAME.h5``; while a writer is open its
shapes go, one shard per committed shape, into the folder ``NAME.h5.parts/`` (each shard is written
to ``*.tmp`` and renamed, which is atomic on POSIX). ``close()`` compacts everything into
``NAME.h5`` (again through a temporary file and a rename) and removes the shards. A reader reads
``NAME.h5`` (if present) and every complete shard, so a killed run leaves every committed shape
readable and nothing half-written.

Inside every HDF5 file (compacted file or shard)::

    /attrs: format="shapeclone-store", version=1, [config (YAML text), created, length_unit]
    /shapes/<id>/                    one group per shape, attrs: index, seed (JSON), provenance (JSON)
        levelset                     float32 (nx, ny, nz), attrs origin (3,), spacing
        mesh/vertices, mesh/faces    optional float64 (n,3) / int64 (m,3)
        descriptors                  attrs name -> float (measured DNA)
        targets                      attrs name -> float (sampled targets, clones only)
        vectors/<name>               optional per-shape vectors (e.g. node radii)
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from ..errors import InputError
from ..geometry.levelset import LevelSet
from ..shape import Shape

h5py = module("h5py")
trimesh = module("trimesh")

FORMAT = "shapeclone-store"
VERSION = 1


def _parts_dir(path: Path) -> Path:
    return path.with_name(path.name + ".parts")


def _json(obj: Any) -> str:
    def default(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        return str(o)

    return json.dumps(obj, default=default, sort_keys=True)


def _write_shape(group: h5py.Group, shape: Shape, index: int, with_mesh: bool) -> None:
    meta = dict(shape.meta)
    group.attrs["index"] = int(index)
    group.attrs["seed"] = _json(meta.pop("seed", None))
    descriptors = meta.pop("descriptors", {}) or {}
    targets = meta.pop("targets", {}) or {}
    vectors = meta.pop("vectors", {}) or {}
    group.attrs["provenance"] = _json(meta)
    ls = shape.levelset  # always stored; computed now if the shape has none yet
    d = group.create_dataset("levelset", data=ls.values, compression="gzip", compression_opts=4, shuffle=True)
    d.attrs["origin"] = ls.origin
    d.attrs["spacing"] = ls.spacing
    if with_mesh:
        m = group.create_group("mesh")
        m.create_dataset("vertices", data=np.asarray(shape.mesh.vertices, float), compression="gzip")
        m.create_dataset("faces", data=np.asarray(shape.mesh.faces, np.int64), compression="gzip")
    dg = group.create_group("descriptors")
    for k, v in descriptors.items():
        dg.attrs[k] = float(v)
    tg = group.create_group("targets")
    for k, v in targets.items():
        tg.attrs[k] = float(v)
    if vectors:
        vg = group.create_group("vectors")
        for k, v in vectors.items():
            vg.create_dataset(k, data=np.asarray(v, float))


def _read_shape(group: h5py.Group) -> Shape:
    mesh = None
    ls = None
    if "levelset" in group:
        d = group["levelset"]
        ls = LevelSet(d[...], np.asarray(d.attrs["origin"]), float(d.attrs["spacing"]))
    if "mesh" in group:
        mesh = trimesh.Trimesh(group["mesh/vertices"][...], group["mesh/faces"][...], process=False)
    meta = json.loads(group.attrs.get("provenance", "{}"))
    meta["seed"] = json.loads(group.attrs.get("seed", "null"))
    meta["descriptors"] = {k: float(v) for k, v in group["descriptors"].attrs.items()} if "descriptors" in group else {}
    meta["targets"] = {k: float(v) for k, v in group["targets"].attrs.items()} if "targets" in group else {}
    if "vectors" in group:
        meta["vectors"] = {k: group["vectors"][k][...] for k in group["vectors"]}
    meta.setdefault("id", group.name.rsplit("/", 1)[-1])
    meta["index"] = int(group.attrs.get("index", 0))
    return Shape(mesh=mesh, levelset=ls, meta=meta, validate=False)


def _check_format(f: h5py.File, path: Path) -> None:
    if f.attrs.get("format") != FORMAT:
        raise InputError(f"{path}: not a shapeclone store (attribute format={f.attrs.get('format')!r}, expected {FORMAT!r})")
    if int(f.attrs.get("version", 0)) > VERSION:
        raise InputError(f"{path}: store version {f.attrs.get('version')} is newer than this shapeclone reads ({VERSION})")


class StoreWriter:
    """Commit shapes one by one; each committed shape survives a kill of the process.

    >>> with StoreWriter("clones.h5", config_text=yaml_text) as w:
    ...     w.append(shape)             # durable when append returns
    """

    def __init__(
        self,
        path: str | Path,
        config_text: str = "",
        length_unit: str = "",
        with_mesh: bool = True,
        overwrite: bool = False,
        attrs: Mapping[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.parts = _parts_dir(self.path)
        if (self.path.exists() or self.parts.exists()) and not overwrite:
            raise InputError(
                f"{self.path}: store already exists; pass overwrite=True (or --set overwrite=true) or choose another output"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if overwrite:
            self._remove_existing()
        self.parts.mkdir(parents=True, exist_ok=True)
        self.config_text = config_text
        self.length_unit = length_unit
        self.with_mesh = with_mesh
        self.attrs = dict(attrs or {})
        self.count = 0
        (self.parts / "header.json").write_text(_json({"config": config_text, "length_unit": length_unit, "attrs": self.attrs}))

    def _remove_existing(self) -> None:
        if self.path.exists():
            self.path.unlink()
        if self.parts.exists():
            for p in self.parts.iterdir():
                p.unlink()
            self.parts.rmdir()

    def _header(self, f: h5py.File) -> None:
        f.attrs["format"] = FORMAT
        f.attrs["version"] = VERSION
        f.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        f.attrs["config"] = self.config_text
        f.attrs["length_unit"] = self.length_unit
        for k, v in self.attrs.items():
            f.attrs[k] = _json(v) if not isinstance(v, (str, int, float)) else v

    def append(self, shape: Shape, index: int | None = None) -> str:
        index = self.count if index is None else int(index)
        sid = str(shape.meta.get("id", f"{index:08d}"))
        final = self.parts / f"{index:09d}.h5"
        tmp = final.with_suffix(".h5.tmp")
        with h5py.File(tmp, "w") as f:
            self._header(f)
            _write_shape(f.create_group("shapes").create_group(sid), shape, index, self.with_mesh)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
        self.count += 1
        return sid

    def close(self) -> Path:
        """Compact the shards into one file (atomically) and remove them."""
        shards = sorted(p for p in self.parts.glob("*.h5"))
        tmp = self.path.with_name(self.path.name + ".tmp")
        with h5py.File(tmp, "w") as out:
            self._header(out)
            g = out.create_group("shapes")
            for shard in shards:
                with h5py.File(shard, "r") as f:
                    for sid in f["shapes"]:
                        f.copy(f["shapes"][sid], g, name=sid)
        os.replace(tmp, self.path)
        for shard in shards:
            shard.unlink()
        for p in self.parts.iterdir():
            p.unlink()
        self.parts.rmdir()
        return self.path

    def __enter__(self) -> StoreWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _files(path: Path) -> list[Path]:
    files = [path] if path.exists() else []
    parts = _parts_dir(path)
    if parts.is_dir():
        files += sorted(parts.glob("*.h5"))
    if not files:
        raise InputError(f"{path}: no such store (nor its shard folder {parts.name})")
    return files


@contextmanager
def _damaged(fp: Path, what: str = "") -> Iterator[None]:
    """h5py's errors on a damaged file (OSError, KeyError, RuntimeError, ValueError) as an InputError naming it."""
    try:
        yield
    except (OSError, KeyError, RuntimeError, ValueError) as exc:
        raise InputError(f"{fp}: {what}unreadable ({exc}); the file is damaged, restore it or remove it") from None


def iter_shapes(path: str | Path) -> Iterator[Shape]:
    """Every complete shape of a store, ordered by index (compacted file and leftover shards)."""
    path = Path(path)
    groups = []
    for fp in _files(path):
        try:
            f = h5py.File(fp, "r")
        except OSError as exc:
            raise InputError(f"{fp}: unreadable HDF5 file ({exc})") from None
        with f, _damaged(fp):
            _check_format(f, fp)
            for sid in f.get("shapes", {}):
                groups.append((int(f["shapes"][sid].attrs.get("index", 0)), fp, sid))
    for _, fp, sid in sorted(groups):
        with _damaged(fp, f"shape {sid} is "), h5py.File(fp, "r") as f:
            shape = _read_shape(f["shapes"][sid])
        yield shape


def read_shapes(path: str | Path) -> list[Shape]:
    return list(iter_shapes(path))


def read_config(path: str | Path) -> str:
    path = Path(path)
    for fp in _files(path):
        if fp.suffix == ".h5":
            with _damaged(fp), h5py.File(fp, "r") as f:
                _check_format(f, fp)
                return str(f.attrs.get("config", ""))
    return ""


def read_attrs(path: str | Path) -> dict[str, Any]:
    """The store's run-level attributes (JSON values decoded), e.g. ``units``, ``population``."""
    path = Path(path)
    for fp in _files(path):
        if fp.suffix == ".h5":
            with _damaged(fp), h5py.File(fp, "r") as f:
                _check_format(f, fp)
                out: dict[str, Any] = {}
                for k, v in f.attrs.items():
                    if isinstance(v, bytes):
                        v = v.decode()
                    if isinstance(v, str) and v[:1] in "{[":
                        try:
                            v = json.loads(v)
                        except ValueError:
                            pass
                    out[k] = v
                return out
    return {}


def read_population(path: str | Path):
    """(DNA table with units, shapes) of a store, reading the shapes once."""
    from ..cloning import dna_from_meta

    shapes = read_shapes(path)
    units = read_attrs(path).get("units", {})
    return dna_from_meta(shapes, units=units if isinstance(units, dict) else None), shapes


def store_dna(path: str | Path):
    """The DNA table stored with the shapes (their measured descriptors, with units)."""
    return read_population(path)[0]
