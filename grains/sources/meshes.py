"""`MeshFolderSource`: parents from a folder of STL/PLY/OBJ surface meshes."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from shapeclone.errors import InputError, ShapeError
from shapeclone.interfaces import Params, Source
from shapeclone.population import Population
from shapeclone.shape import MESH_SUFFIXES, Shape


class MeshFolderSource(Source):
    """Parents from a folder of closed surface meshes (STL, PLY or OBJ; one grain per file).

    Files matching ``pattern`` are read in sorted order with ``Shape.load``, which validates each
    mesh (watertight, consistently wound, positive volume, no self-intersection). With
    ``repair=True`` invalid meshes are repaired by manifold3d (recorded in meta['repaired']).
    An invalid or unreadable file raises an error naming it, unless ``skip_invalid=True``: then
    it is skipped and listed in the report with the reason. ``scale`` multiplies coordinates
    (e.g. 0.001 for files in micrometres when length_unit is mm).
    """

    class Params(Params):
        path: str = Field(..., min_length=1, description="folder holding the mesh files")
        pattern: str = Field(
            "*",
            min_length=1,
            description="glob of the files in the folder (e.g. '*.stl', '**/*.ply'); only .stl/.ply/.obj are read",
        )
        repair: bool = Field(False, description="repair invalid meshes with manifold3d instead of rejecting them")
        skip_invalid: bool = Field(False, description="skip (and report) invalid files instead of raising an error")
        scale: float = Field(1.0, gt=0, description="factor applied to the coordinates of every mesh")
        length_unit: str = Field("", description="physical unit of the (scaled) coordinates, e.g. mm")

    @classmethod
    def _conformance_inputs(cls, workdir: Path) -> dict:
        """The conformance kit's input: a folder holding two of its analytic shapes as STL files."""
        from shapeclone.testing import kit_shapes

        for shape in kit_shapes(2):
            shape.save(Path(workdir) / f"{shape.meta['id']}.stl")
        return {"params": {"path": str(workdir)}}

    def load(self) -> Population:
        p = self.params
        folder = Path(p.path)
        if not folder.is_dir():
            raise InputError(f"{folder}: no such folder; pass path= a folder of .stl/.ply/.obj meshes")
        files = sorted(f for f in folder.glob(p.pattern) if f.is_file() and f.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise InputError(f"{folder}: no {'/'.join(MESH_SUFFIXES)} files match pattern {p.pattern!r}")
        shapes: list[Shape] = []
        invalid: dict[str, str] = {}
        repaired: list[str] = []
        for f in files:
            try:
                shape = Shape.load(f, repair=p.repair)
            except (InputError, ShapeError) as exc:
                if not p.skip_invalid:
                    raise type(exc)(f"{exc} (pass skip_invalid=true to skip such files)") from None
                invalid[str(f)] = str(exc)
                continue
            if p.scale != 1.0:
                shape = shape.scaled(p.scale)
            shape = shape.with_meta(id=f.stem, source=str(f))
            if "repaired" in shape.meta:
                repaired.append(str(f))
            shapes.append(shape)
        if not shapes:
            raise InputError(f"{folder}: none of the {len(files)} mesh files is valid: " + "; ".join(invalid.values()))
        report = {
            "folder": str(folder),
            "files_found": len(files),
            "kept": len(shapes),
            "repaired": repaired,
            "dropped_invalid": len(invalid),
            "invalid": invalid,
        }
        return Population(shapes=shapes, name=folder.name, length_unit=p.length_unit, report=report)
