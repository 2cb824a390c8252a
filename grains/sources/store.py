"""`StoreSource`: parents (or earlier clones) read back from a shapeclone HDF5 store."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import InputError
from shapeclone.interfaces import Params, Source
from shapeclone.io.store import read_shapes
from shapeclone.population import Population

h5py = module("h5py")


def store_length_unit(path: Path) -> str:
    """The length unit recorded in a compacted store file ('' when absent or unreadable here;
    shapeclone.io.store reports unreadable files itself)."""
    if not path.is_file():
        return ""
    try:
        with h5py.File(path, "r") as f:
            return str(f.attrs.get("length_unit", ""))
    except OSError:
        return ""


class StoreSource(Source):
    """Shapes read back from an HDF5 store written by shapeclone (``shapeclone.io.store``).

    Reads the compacted ``NAME.h5`` plus any complete shards a killed writer left in
    ``NAME.h5.parts/``.
    Each stored shape keeps its level set, mesh (when stored) and provenance; the measured
    descriptors stay in ``meta['descriptors']``. ``limit`` keeps the first shapes by index.
    """

    class Params(Params):
        path: str = Field(..., min_length=1, description="the store file NAME.h5 written by shapeclone")
        limit: int | None = Field(None, ge=1, description="read only the first `limit` shapes (by index); empty: all")
        length_unit: str = Field("", description="unit of lengths; empty: the unit recorded in the store")

    @classmethod
    def _conformance_inputs(cls, workdir: Path) -> dict:
        """The conformance kit's input: a store holding two of its analytic shapes."""
        from shapeclone.io.store import StoreWriter
        from shapeclone.testing import kit_shapes

        path = Path(workdir) / "kit.h5"
        with StoreWriter(path, length_unit="mm", overwrite=True) as writer:
            for shape in kit_shapes(2):
                writer.append(shape)
        return {"params": {"path": str(path)}}

    def load(self) -> Population:
        p = self.params
        path = Path(p.path)
        shapes = read_shapes(path)  # raises InputError naming the file for a missing / foreign store
        if not shapes:
            raise InputError(f"{path}: the store holds no shapes")
        found = len(shapes)
        if p.limit is not None:
            shapes = shapes[: p.limit]
        unit = p.length_unit or store_length_unit(path)
        report = {"file": str(path), "found": found, "kept": len(shapes)}
        return Population(shapes=shapes, name=path.name.removesuffix(".h5"), length_unit=unit, report=report)
