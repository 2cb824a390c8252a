"""The shape store: many shapes in HDF5, safe against a killed writer.

Layout (documented in docs/store.md). A store is a file ``NAME.h5``; while a writer is open its
shapes go, one shard per committed shape, into the folder ``NAME.h5.parts/`` (each shard is written
to ``*.tmp`` and renamed, which is atomic on POSIX). ``close()`` compacts everything into
``NAME.h5`` (again through a temporary file and a rename) and removes the shards. A reader reads
``NAME.h5`` (if present) and every complete shard whose index it does not hold, so a killed run
leaves every committed shape readable once and nothing half-written. The compacted file records
``complete`` (False: the run stopped early); a store of shards only is incomplete too.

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

import hashlib
import json
import logging
import os
import time
from collections.abc import Collection, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from ..errors import InputError, ShapeCloneError, StoreWriteError
from ..geometry.levelset import LevelSet
from ..shape import Shape

h5py = module("h5py")
trimesh = module("trimesh")

FORMAT = "shapeclone-store"
WRITE_FAILED = False  # a write failed in this process (libhdf5 keeps the failed file open)
VERSION = 1
log = logging.getLogger("shapeclone")


def checksum_path(path: Path) -> Path:
    """``NAME.h5.sha256``: the compacted file's SHA-256, written when it is complete on disk."""
    return path.with_name(path.name + ".sha256")


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_VERIFIED: set[tuple[str, int, int]] = set()  # (path, mtime, size) of files whose checksum matched


def verify_checksum(fp: Path) -> None:
    """Refuse a compacted file whose bytes no longer match its checksum, before libhdf5 parses it
    (some damaged HDF5 metadata make libhdf5 loop for ever); files without one are not checked."""
    side = checksum_path(fp)
    if not side.exists() or not fp.exists():
        return
    st = fp.stat()
    key = (str(fp), st.st_mtime_ns, st.st_size)
    if key in _VERIFIED:
        return
    try:
        expected = side.read_text().split()[0]
    except (OSError, UnicodeDecodeError, IndexError):
        raise InputError(f"{side}: unreadable checksum of {fp.name}; remove it to read {fp.name} unchecked") from None
    if file_digest(fp) != expected:
        raise InputError(
            f"{fp}: damaged: its bytes do not match its checksum {side.name}; restore it from a copy, or remove both files"
        )
    _VERIFIED.add(key)


def _write_checksum(path: Path) -> None:
    side = checksum_path(path)
    tmp = side.with_name(side.name + ".tmp")
    tmp.write_text(f"{file_digest(path)}  {path.name}\n")
    os.replace(tmp, side)


def _parts_dir(path: Path) -> Path:
    return path.with_name(path.name + ".parts")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _json(obj: Any) -> str:
    return json.dumps(obj, default=_json_default, sort_keys=True)


def _shard_index(shard: Path) -> int:
    return int(shard.name.split(".", 1)[0])


def _write_shape(group: h5py.Group, shape: Shape, index: int, with_mesh: bool) -> None:
    meta = dict(shape.meta)
    group.attrs["index"] = int(index)
    group.attrs["seed"] = _json(meta.pop("seed", None))
    descriptors = meta.pop("descriptors", {}) or {}
    targets = meta.pop("targets", {}) or {}
    vectors = meta.pop("vectors", {}) or {}
    attempt_log = meta.pop("attempt_log", None)
    if attempt_log is not None:  # key order kept: the targets table's columns follow it
        group.attrs["attempt_log"] = json.dumps(attempt_log, default=_json_default)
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
    return Shape(mesh=mesh, levelset=ls, meta=_read_meta(group), validate=False)


def _read_meta(group: h5py.Group) -> dict[str, Any]:
    """A stored shape's record (provenance, seed, descriptors, targets, vectors, id, index)."""
    meta = json.loads(group.attrs.get("provenance", "{}"))
    if "attempt_log" in group.attrs:
        meta["attempt_log"] = json.loads(group.attrs["attempt_log"])
    meta["seed"] = json.loads(group.attrs.get("seed", "null"))
    meta["descriptors"] = {k: float(v) for k, v in group["descriptors"].attrs.items()} if "descriptors" in group else {}
    meta["targets"] = {k: float(v) for k, v in group["targets"].attrs.items()} if "targets" in group else {}
    if "vectors" in group:
        meta["vectors"] = {k: group["vectors"][k][...] for k in group["vectors"]}
    meta.setdefault("id", group.name.rsplit("/", 1)[-1])
    meta["index"] = int(group.attrs.get("index", 0))
    return meta


def _check_format(f: h5py.File, path: Path) -> None:
    if f.attrs.get("format") != FORMAT:
        raise InputError(f"{path}: not a shapeclone store (attribute format={f.attrs.get('format')!r}, expected {FORMAT!r})")
    if int(f.attrs.get("version", 0)) > VERSION:
        raise InputError(f"{path}: store version {f.attrs.get('version')} is newer than this shapeclone reads ({VERSION})")


class StoreWriter:
    """Commit shapes one by one; each committed shape survives a kill of the process.

    >>> with StoreWriter("clones.h5", config_text=yaml_text) as w:
    ...     w.append(shape)             # durable when append returns

    ``resume=True`` continues a store a stopped writer left (its compacted file and shards kept;
    :attr:`indices` are the shapes it holds).
    """

    def __init__(
        self,
        path: str | Path,
        config_text: str = "",
        length_unit: str = "",
        with_mesh: bool = True,
        overwrite: bool = False,
        attrs: Mapping[str, Any] | None = None,
        resume: bool = False,
    ) -> None:
        self.path = Path(path)
        self.parts = _parts_dir(self.path)
        if (self.path.exists() or self.parts.exists()) and not (overwrite or resume):
            raise InputError(
                f"{self.path}: store already exists; pass overwrite=True (or --set overwrite=true) or choose another output"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if overwrite and not resume:
            self._remove_existing()
        self.parts.mkdir(parents=True, exist_ok=True)
        self.config_text = config_text
        self.length_unit = length_unit
        self.with_mesh = with_mesh
        self.attrs = dict(attrs or {})
        self.indices: set[int] = self._tidy() if resume else set()
        self.count = len(self.indices)
        (self.parts / "header.json").write_text(_json({"config": config_text, "length_unit": length_unit, "attrs": self.attrs}))

    def _remove_existing(self) -> None:
        if self.path.exists():
            self.path.unlink()
        if self.parts.exists():
            for p in self.parts.iterdir():
                p.unlink()
            self.parts.rmdir()

    def _tidy(self) -> set[int]:
        """Drop what a killed writer left half-done (temporary files, shards already compacted);
        the indices of the shapes kept."""
        for tmp in [*self.parts.glob("*.tmp"), self.path.with_name(self.path.name + ".tmp")]:
            tmp.unlink(missing_ok=True)
        held = _compacted_indices(self.path)
        for shard in self.parts.glob("*.h5"):
            if _shard_index(shard) in held:
                shard.unlink()
        return held | {_shard_index(p) for p in self.parts.glob("*.h5")}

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
        with self._failing(tmp, f"shape {sid}"):
            with h5py.File(tmp, "w") as f:
                self._header(f)
                _write_shape(f.create_group("shapes").create_group(sid), shape, index, self.with_mesh)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, final)
        self.indices.add(index)
        self.count += 1
        return sid

    def close(self, complete: bool = True) -> Path:
        """Compact the compacted file (when resumed) and the shards into one file, atomically, then
        remove the shards; ``complete=False`` marks a store of a run that stopped early. A kill at
        any point leaves each shape readable once: readers skip shards the compacted file holds."""
        shards = sorted(self.parts.glob("*.h5"))
        tmp = self.path.with_name(self.path.name + ".tmp")
        with self._failing(tmp, "the compacted file"):
            with h5py.File(tmp, "w") as out:
                self._header(out)
                out.attrs["complete"] = bool(complete)
                g = out.create_group("shapes")
                for src in ([self.path] if self.path.exists() else []) + shards:
                    with h5py.File(src, "r") as f:
                        for sid in f["shapes"]:
                            if sid not in g:
                                f.copy(f["shapes"][sid], g, name=sid)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        checksum_path(self.path).unlink(missing_ok=True)  # never a stale checksum beside the new file
        os.replace(tmp, self.path)
        side = checksum_path(self.path)
        with self._failing(side.with_name(side.name + ".tmp"), "the checksum"):
            _write_checksum(self.path)
        for shard in shards:
            shard.unlink()
        for p in self.parts.iterdir():
            p.unlink()
        self.parts.rmdir()
        return self.path

    @contextmanager
    def _failing(self, tmp: Path, what: str) -> Iterator[None]:
        """A failed write (full disk, file-size limit: HDF5 raises OSError or RuntimeError) as one
        sentence; its partial file removed, every shape committed before kept."""
        try:
            yield
        except (OSError, RuntimeError) as exc:
            global WRITE_FAILED
            WRITE_FAILED = True  # the command exits without the teardown libhdf5 would crash in (cli.console)
            tmp.unlink(missing_ok=True)
            fixes = {
                "File too large": "the file grew past the largest this process may write (ulimit -f): raise the limit",
                "No space left on device": "the disk is full: free space",
                "Permission denied": "permission denied: fix the folder's permissions",
            }
            reason, fix = next(((m, f) for m, f in fixes.items() if m in str(exc)), (str(exc), "fix the cause"))
            raise StoreWriteError(
                f"{self.path}: cannot write {what} ({reason}); the {len(self.indices)} shapes committed before are kept "
                f"in {self.parts.name}/ ({fix}, then `shapeclone run --resume` continues the run)"
            ) from None

    def __enter__(self) -> StoreWriter:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(complete=exc_type is None)


def _open(fp: Path) -> h5py.File:
    verify_checksum(fp)
    try:
        f = h5py.File(fp, "r")
    except OSError as exc:
        raise InputError(f"{fp}: unreadable HDF5 file ({exc})") from None
    with _damaged(fp):
        _check_format(f, fp)
    return f


def _compacted_indices(path: Path) -> set[int]:
    if not path.exists():
        return set()
    with _open(path) as f:
        return {int(g.attrs.get("index", 0)) for g in f.get("shapes", {}).values()}


def _files(path: Path) -> list[Path]:
    """The compacted file (if any), then the shards whose index it does not hold."""
    files = [path] if path.exists() else []
    parts = _parts_dir(path)
    if parts.is_dir():
        held = _compacted_indices(path)
        files += [p for p in sorted(parts.glob("*.h5")) if _shard_index(p) not in held]
    if not files:
        raise InputError(f"{path}: no such store (nor its shard folder {parts.name})")
    return files


@contextmanager
def _damaged(fp: Path, what: str = "") -> Iterator[None]:
    """h5py's errors on a damaged file (OSError, KeyError, RuntimeError, ValueError) as an InputError naming it."""
    try:
        yield
    except ShapeCloneError:
        raise  # already a sentence (e.g. not a shapeclone store)
    except (OSError, KeyError, RuntimeError, ValueError) as exc:
        raise InputError(f"{fp}: {what}unreadable ({exc}); the file is damaged, restore it or remove it") from None


def store_complete(path: str | Path) -> bool:
    """False for a store whose writer stopped early (interrupted, killed, or still writing)."""
    path = Path(path)
    _files(path)
    if not path.exists():
        return False
    with _open(path) as f, _damaged(path):
        return bool(f.attrs.get("complete", True))


def _index_groups(path: Path) -> list[tuple[int, Path, str]]:
    groups = []
    for fp in _files(path):
        with _open(fp) as f, _damaged(fp):
            for sid in f.get("shapes", {}):
                groups.append((int(f["shapes"][sid].attrs.get("index", 0)), fp, sid))
    return sorted(groups)


def _warn_incomplete(path: Path, n: int) -> None:
    if not store_complete(path):
        log.warning(f"{path}: incomplete store ({n} shapes): its run stopped early; `shapeclone run --resume` continues it")


def iter_records(path: str | Path) -> Iterator[dict[str, Any]]:
    """Every shape's record (:func:`iter_shapes`' ``meta``) without its level set or mesh, ordered by index."""
    path = Path(path)
    for _, fp, sid in _index_groups(path):
        with _damaged(fp, f"shape {sid} is "), h5py.File(fp, "r") as f:
            yield _read_meta(f["shapes"][sid])


def iter_shapes(path: str | Path, indices: Collection[int] | None = None) -> Iterator[Shape]:
    """Every complete shape of a store (or those of ``indices``), ordered by index, each once; an
    incomplete store read whole is reported in the log."""
    path = Path(path)
    groups = _index_groups(path)
    if indices is None:
        _warn_incomplete(path, len(groups))
    for i, fp, sid in groups:
        if indices is None or i in indices:
            with _damaged(fp, f"shape {sid} is "), h5py.File(fp, "r") as f:
                shape = _read_shape(f["shapes"][sid])
            yield shape


def read_shapes(path: str | Path) -> list[Shape]:
    return list(iter_shapes(path))


def read_config(path: str | Path) -> str:
    path = Path(path)
    for fp in _files(path):
        if fp.suffix == ".h5":
            verify_checksum(fp)
            with _damaged(fp), h5py.File(fp, "r") as f:
                _check_format(f, fp)
                return str(f.attrs.get("config", ""))
    return ""


def read_attrs(path: str | Path) -> dict[str, Any]:
    """The store's run-level attributes (JSON values decoded), e.g. ``units``, ``population``."""
    path = Path(path)
    for fp in _files(path):
        if fp.suffix == ".h5":
            verify_checksum(fp)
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
