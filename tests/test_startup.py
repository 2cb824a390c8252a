"""First contact: the package and the CLI start without the heavy libraries, --version and -v/-q
work, and the README's Python tour runs as written (open3d is nowhere in the default path)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import shapeclone

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("trimesh", "scipy", "numba", "matplotlib", "dask", "h5py", "skimage", "manifold3d", "open3d")


def _run(code: str, *args: str, env: dict | None = None, cwd=None, timeout: int = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout)


@pytest.mark.parametrize("argv", [None, ["plugins"], ["--help"]], ids=["import", "plugins", "help"])
def test_package_and_cli_import_no_heavy_library(argv):
    code = textwrap.dedent(f"""
        import contextlib, io, sys
        import shapeclone, shapeclone.cli
        argv = {argv!r}
        if argv:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
                shapeclone.cli.main(argv)
        print(",".join(m for m in {HEAVY!r} if m in sys.modules))
    """)
    res = _run(code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1:] in ([], [""]), f"imported at start: {res.stdout.strip()}"


def test_every_bundled_plugin_loads_with_deferred_imports():
    from shapeclone.registry import list_plugins

    rows = list_plugins()
    assert len(rows) >= 20 and not {f"{r['kind']}:{r['name']}": r["error"] for r in rows if "error" in r}


def test_lazy_names_resolve():
    assert shapeclone.Shape.__name__ == "Shape" and shapeclone.LevelSet.__name__ == "LevelSet"
    assert {"Shape", "Population", "Descriptor"} <= set(dir(shapeclone))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        shapeclone.nope  # noqa: B018


def test_version_and_verbosity_flags(capsys):
    import logging

    from shapeclone.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"shapeclone {shapeclone.__version__}"
    assert main(["-qq", "plugins", "--kind", "samplers"]) == 0
    assert logging.getLogger("shapeclone").level == logging.ERROR
    main(["-v", "plugins", "--kind", "samplers"])
    assert logging.getLogger("grains").level == logging.DEBUG
    assert len([h for h in logging.getLogger("shapeclone").handlers if getattr(h, "_shapeclone_cli", False)]) == 1


@pytest.mark.slow
def test_readme_python_tour_runs_verbatim(tmp_path):
    """The tour's code block from README.md, its clone count cut from 500 to 6, run as a script
    (its Dask workers re-import it) with open3d made unimportable."""
    block = re.search(r"### Python\n```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    assert ".clone(500," in block
    (tmp_path / "tour.py").write_text(block.replace(".clone(500,", ".clone(6,"))
    blocker = tmp_path / "blocked" / "open3d"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text("raise ImportError('open3d is not installed here')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(blocker.parent), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "tour.py"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (tmp_path / "report" / "index.html").is_file()
