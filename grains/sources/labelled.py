"""`LabelledVolumeSource`: parents from an integer label volume made by another tool."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import Field

from shapeclone.errors import InputError
from shapeclone.interfaces import Source
from shapeclone.population import Population

from .segmentation import GrainMeshingParams, equivalent_diameter, mesh_labels

LABEL_SUFFIXES = (".tif", ".tiff", ".npy", ".npz")


def read_labels(path: str | Path, key: str = "") -> np.ndarray:
    """An integer 3-D label volume from a TIFF, a .npy, or one array of a .npz (``key``, or its
    only array). Raises InputError naming the file for anything else."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such label volume file; pass path= a .tif, .npy or .npz of integer labels")
    suffix = path.suffix.lower()
    if suffix not in LABEL_SUFFIXES:
        raise InputError(f"{path}: unsupported label volume format {path.suffix!r}; use one of {', '.join(LABEL_SUFFIXES)}")
    try:
        if suffix in (".tif", ".tiff"):
            import tifffile

            labels = tifffile.imread(str(path))
        elif suffix == ".npy":
            labels = np.load(path, allow_pickle=False)
        else:
            with np.load(path, allow_pickle=False) as archive:
                names = list(archive.files)
                if key:
                    if key not in names:
                        raise InputError(f"{path}: no array {key!r} in the archive; it holds {', '.join(names)}")
                    labels = archive[key]
                elif len(names) == 1:
                    labels = archive[names[0]]
                else:
                    raise InputError(
                        f"{path}: the archive holds {len(names)} arrays ({', '.join(names)}); pass key= the label array's name"
                    )
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{path}: cannot read label volume ({exc})") from exc
    labels = np.squeeze(np.asarray(labels))
    if labels.ndim != 3:
        raise InputError(f"{path}: expected a 3-D label volume, got shape {labels.shape}")
    if not np.issubdtype(labels.dtype, np.integer):
        if np.issubdtype(labels.dtype, np.floating) and np.all(np.isfinite(labels)) and np.all(labels == np.round(labels)):
            labels = labels.astype(np.int64)  # whole-number floats (some tools save labels so)
        else:
            raise InputError(
                f"{path}: label volume has non-integer values (dtype {labels.dtype}); labels must be whole numbers, 0 = background"
            )
    if labels.min() < 0:
        raise InputError(
            f"{path}: label volume has negative labels (min {labels.min()}); use 0 for background and 1..n for grains"
        )
    if labels.max() == 0:
        raise InputError(f"{path}: label volume holds only background (0); no grains to load")
    return labels


def two_balls(n: int, dtype=np.int32) -> np.ndarray:
    """An n³ volume with two labelled balls (1 and 2) clear of its faces, e.g. a source's test input."""
    x, y, z = np.mgrid[:n, :n, :n] * (24.0 / n)
    labels = np.zeros((n, n, n), dtype)
    labels[(x - 7) ** 2 + (y - 7) ** 2 + (z - 8) ** 2 <= 16] = 1
    labels[(x - 16) ** 2 + (y - 15) ** 2 + (z - 14) ** 2 <= 22] = 2
    return labels


class LabelledVolumeSource(Source):
    """Parents from an integer label volume (0 = background, one positive label per grain).

    The volume typically comes from another segmentation tool (TIFF, .npy or .npz).
    Every label becomes one Shape as in the CT source: grains touching a face of the volume are
    excluded and counted, labels under ``min_voxels`` are dropped, and each kept grain gets a
    watertight marching-cubes mesh of its lightly smoothed indicator plus an exact signed-distance
    level set at the volume's resolution (spacing = ``voxel_size``).
    """

    class Params(GrainMeshingParams):
        path: str = Field(
            ..., min_length=1, description="label volume: .tif/.tiff, .npy or .npz (integer labels, 0 = background)"
        )
        key: str = Field("", description="array name inside a .npz holding several arrays")

    @classmethod
    def _conformance_inputs(cls, workdir: Path) -> dict:
        """The conformance kit's input: a 24³ .npy label volume holding two balls."""
        path = Path(workdir) / "two_balls.npy"
        np.save(path, two_balls(24, dtype=np.int32))
        return {"params": {"path": str(path)}}

    def load(self) -> Population:
        p = self.params
        path = Path(p.path)
        labels = read_labels(path, p.key)
        shapes, report = mesh_labels(labels, p, path)
        if not shapes:
            raise InputError(
                f"{path}: no usable grains ({report['labels_found']} labels: {report['dropped_border']} touch the border, "
                f"{report['dropped_small']} under min_voxels={p.min_voxels}, {report['dropped_invalid']} invalid); "
                "lower min_voxels or pass drop_border=false"
            )
        report.update(
            {
                "file": str(path),
                "volume_shape": list(labels.shape),
                "mean_equivalent_diameter_voxels": float(equivalent_diameter([s.meta["voxels"] for s in shapes]).mean()),
            }
        )
        return Population(shapes=shapes, name=path.stem, length_unit=p.length_unit, report=report)
