"""The core knows no grain: no module under shapeclone/ imports `grains` (lazily or by name), and
the core's package data holds no grain data."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "shapeclone"
FORBIDDEN = "grains"
DATA_SUFFIXES = {".tif", ".tiff", ".yaml", ".yml", ".h5", ".csv", ".npy", ".npz", ".stl", ".obj", ".ply", ".vtk", ".raw"}


def _names_grains(name: str | None) -> bool:
    return bool(name) and (name == FORBIDDEN or name.startswith(FORBIDDEN + "."))


def grain_imports(source: str, filename: str = "<string>") -> list[str]:
    """Every place in ``source`` that imports `grains` or names one of its modules, as 'line: what'."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            found += [f"{node.lineno}: import {a.name}" for a in node.names if _names_grains(a.name)]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and _names_grains(node.module):
            found.append(f"{node.lineno}: from {node.module} import ...")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and _names_grains(node.value.split(":")[0].strip()):
            # import_module("grains..."), __import__("grains"), an entry-point value "grains.x:Y"
            found.append(f"{node.lineno}: string {node.value!r}")
    return found


@pytest.mark.parametrize(
    "source,hits",
    [
        ("import grains", 1),
        ("import grains.sources.xrct as x", 1),
        ("from grains.tables import sand_atlas", 1),
        ("def f():\n    from grains import runs\n", 1),
        ("import importlib\nimportlib.import_module('grains.runs')", 1),
        ("__import__('grains')", 1),
        ("EP = 'grains.runs:DefaultRun'", 1),
        ("import grainsize", 0),
        ("from .geometry import levelset", 0),
        ("x = 'the grains of a scan'", 0),
        ("from shapeclone.grains import x", 0),
    ],
)
def test_the_checker_sees_every_kind_of_import(source, hits):
    assert len(grain_imports(source)) == hits


def test_no_core_module_imports_grains():
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 10
    offences = [f"{p.relative_to(ROOT)}:{hit}" for p in files for hit in grain_imports(p.read_text(encoding="utf-8"), str(p))]
    assert offences == []


def test_the_core_ships_no_grain_data():
    data = [p.relative_to(ROOT) for p in CORE.rglob("*") if p.is_file() and p.suffix.lower() in DATA_SUFFIXES]
    assert data == []
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"].get("package-data", {})
    assert not [
        pat
        for pat in package_data.get("shapeclone", [])
        if pat.startswith(("data", "configs")) or pat.endswith((".tif", ".yaml"))
    ]
    assert {"data/snow/*", "runs/*.yaml"} <= set(package_data["grains"])
