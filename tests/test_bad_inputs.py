"""Every bad input or condition gets one sentence naming the file, field or value, and an exit status (docs/failures.md)."""

from __future__ import annotations

import errno
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shapeclone import resources
from shapeclone.cli import main
from shapeclone.config import apply_overrides, read_yaml
from shapeclone.errors import EXIT_ENVIRONMENT, EXIT_INPUT, ConfigError, InputError, ResourceError, explain
from shapeclone.population import DNA, constant_columns

ROOT = os.geteuid() == 0 if hasattr(os, "geteuid") else False


def run_cli(capsys, *argv: str) -> tuple[int, str]:
    """(exit status, stderr) of ``shapeclone ARGV``; asserts no traceback came out."""
    status = main(list(argv))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, err


def tiny_config(tmp_path: Path, parents: str = "{name: synthetic_harmonics, count: 4, l_max: 4}", **extra: str) -> Path:
    """A config that extracts a few synthetic parents (no cloning) into tmp_path/out."""
    lines = [f"parents: {parents}", "descriptors: [volume_surface]", "steps: [extract]", f"output: {tmp_path / 'out'}"]
    lines += [f"{k}: {v}" for k, v in extra.items()]
    path = tmp_path / "tiny.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


# -- config files and --set ------------------------------------------------------------------
def test_a_config_that_is_not_utf8_names_the_byte_and_line(tmp_path, capsys):
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes("name: caf\xe9\n".encode("latin-1"))
    status, err = run_cli(capsys, "run", str(bad))
    assert status == EXIT_INPUT
    assert f"{bad}: not UTF-8 text (byte 0xe9 on line 1); save the config as UTF-8" in err


def test_a_config_path_that_is_a_folder_is_refused(tmp_path, capsys):
    status, err = run_cli(capsys, "extract", str(tmp_path))
    assert status == EXIT_INPUT and f"{tmp_path}: is a folder, not a config file" in err


def test_a_duplicate_yaml_key_is_refused_with_its_line(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: a\nclone:\n  count: 3\n  workers: 1\n  count: 5\n")
    with pytest.raises(ConfigError, match=r"line 5, column 3: duplicate key 'count' \(first on line 3\)"):
        read_yaml(path)
    path.write_text("base: &b {x: 1}\nother:\n  <<: *b\n  x: 2\n")  # a merge key's values may be overridden
    assert read_yaml(path)["other"] == {"x": 2}


@pytest.mark.parametrize(
    "override, message",
    [
        (
            "clone.count=[1,2",
            "--set clone.count=[1,2: the value is not valid YAML (line 1, column 5: while parsing a flow sequence",
        ),
        (
            "clone.count.x=1",
            "--set clone.count.x: clone.count is 300 (int), not a section with keys; set clone.count=VALUE instead",
        ),
        ("seed.a.b=1", "--set seed.a.b: seed is 0 (int), not a section with keys"),
        ("clone.count={a: 1, a: 2}", "duplicate key 'a'"),
    ],
)
def test_a_bad_set_is_one_sentence(override, message, capsys):
    with pytest.raises(ConfigError) as exc:
        apply_overrides({"seed": 0, "clone": {"count": 300}}, [override])
    assert message in str(exc.value)
    status, err = run_cli(capsys, "run", "--set", override)
    assert status == EXIT_INPUT and "configuration error" in err


# -- output folders --------------------------------------------------------------------------
def test_an_output_that_is_a_file_or_under_one_is_refused_before_anything_is_written(tmp_path, capsys):
    config = tiny_config(tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    status, err = run_cli(capsys, "extract", str(config), "--set", f"output={blocker}")
    assert status == EXIT_INPUT and f"output: {blocker} is a file, not a folder; choose another output" in err
    status, err = run_cli(capsys, "extract", str(config), "--set", f"output={blocker}/sub/dir")
    assert status == EXIT_INPUT and f"output: {blocker}/sub/dir cannot be made, {blocker} is a file" in err
    status, err = run_cli(capsys, "extract", str(config), "--set", "output=")
    assert status == EXIT_INPUT and "output: empty" in err
    assert blocker.read_text() == "x" and sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "tiny.yaml"]


@pytest.mark.skipif(ROOT, reason="root writes into read-only folders: the permission check cannot fail as root")
def test_an_output_under_a_read_only_parent_is_refused(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        status, err = run_cli(capsys, "extract", str(tiny_config(tmp_path)), "--set", f"output={locked}/out")
    finally:
        locked.chmod(0o700)
    assert status == EXIT_ENVIRONMENT and f"cannot write in {locked}" in err


def test_the_permission_check_names_the_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(resources.os, "access", lambda path, mode: False)  # as a read-only parent answers
    with pytest.raises(ResourceError, match=rf"^output: cannot write in {tmp_path} \(permission denied"):
        resources.check_output_folder(tmp_path / "new")


def test_compare_into_a_file_is_refused(tmp_path, capsys):
    table = tmp_path / "t.csv"
    table.write_text("x,y\n1,2\n2,3\n3,5\n")
    status, err = run_cli(capsys, "compare", str(table), str(table), "-o", str(table))
    assert status == EXIT_INPUT and f"-o: {table} is a file, not a folder" in err


# -- stores and compare ----------------------------------------------------------------------
def test_a_zeroed_store_is_an_input_error_as_a_source_and_in_compare(tmp_path, capsys):
    zero = tmp_path / "zero.h5"
    zero.write_bytes(bytes(65536))
    status, err = run_cli(capsys, "compare", str(zero), str(zero), "-o", str(tmp_path / "cmp"))
    assert status == EXIT_INPUT and f"{zero}: unreadable HDF5 file" in err
    config = tiny_config(tmp_path, parents=f"{{name: store, path: {zero}}}")
    status, err = run_cli(capsys, "extract", str(config))
    assert status == EXIT_INPUT and f"{zero}: unreadable HDF5 file" in err


def test_a_real_store_with_its_first_64_kib_zeroed_is_an_input_error(tmp_path, capsys):
    from shapeclone.geometry.levelset import LevelSet
    from shapeclone.io.store import StoreWriter
    from shapeclone.shape import Shape

    store = tmp_path / "s.h5"
    rng = np.random.default_rng(0)
    with StoreWriter(store, with_mesh=False) as w:  # noise does not compress: the file is past 64 KiB
        for _ in range(2):
            w.append(Shape(levelset=LevelSet(rng.random((24, 24, 24)) - 0.5, np.zeros(3), 0.1), validate=False))
    data = bytearray(store.read_bytes())
    assert len(data) > 65536
    data[:65536] = bytes(65536)
    store.write_bytes(bytes(data))
    status, err = run_cli(capsys, "compare", str(store), str(store), "-o", str(tmp_path / "cmp"))
    assert status == EXIT_INPUT and f"{store}: damaged: its bytes do not match its checksum s.h5.sha256" in err
    (tmp_path / "s.h5.sha256").unlink()  # without its checksum, libhdf5's own refusal
    status, err = run_cli(capsys, "compare", str(store), str(store), "-o", str(tmp_path / "cmp"))
    assert status == EXIT_INPUT and f"{store}: unreadable HDF5 file" in err


def test_a_store_damaged_inside_names_the_file_and_shape(tmp_path, capsys):
    from shapeclone.geometry.levelset import LevelSet
    from shapeclone.io.store import StoreWriter
    from shapeclone.shape import Shape

    store = tmp_path / "s.h5"
    grid = np.linspace(-1, 1, 24)
    phi = np.sqrt(sum(g**2 for g in np.meshgrid(grid, grid, grid, indexing="ij"))) - 0.7
    with StoreWriter(store, with_mesh=False) as w:
        for i in range(3):
            w.append(Shape(levelset=LevelSet(phi + 0.01 * i, np.zeros(3), grid[1] - grid[0]), validate=False))
    data = bytearray(store.read_bytes())
    half = len(data) // 2
    data[half : half + 4096] = bytes(4096)  # inside the compressed level sets, past the file's metadata
    store.write_bytes(bytes(data))
    status, err = run_cli(capsys, "compare", str(store), str(store), "-o", str(tmp_path / "cmp"))
    assert status == EXIT_INPUT and f"{store}: " in err and ("unreadable" in err or "damaged" in err)


def test_compare_on_a_folder_names_the_files_inside(tmp_path, capsys):
    (tmp_path / "clones.h5").write_bytes(b"")
    status, err = run_cli(capsys, "compare", str(tmp_path), str(tmp_path))
    assert status == EXIT_INPUT
    assert f"{tmp_path}: is a folder; pass a store (.h5) or a table (.csv) inside it (it holds clones.h5)" in err


# -- the safety net: OSError and anything else ------------------------------------------------
@pytest.mark.parametrize(
    "exc, status, words",
    [
        (OSError(errno.ENOSPC, "No space left on device", "/data/out/clones.h5"), EXIT_ENVIRONMENT, "the disk is full"),
        (OSError(errno.EDQUOT, "Disk quota exceeded", "/data/x"), EXIT_ENVIRONMENT, "quota"),
        (OSError(errno.EROFS, "Read-only file system", "/mnt/ro/x"), EXIT_ENVIRONMENT, "read-only"),
        (OSError(errno.EFBIG, "File too large", "/data/x"), EXIT_ENVIRONMENT, "ulimit -f"),
        (PermissionError(errno.EACCES, "Permission denied", "/root/x"), EXIT_ENVIRONMENT, "permission denied"),
        (IsADirectoryError(errno.EISDIR, "Is a directory", "/data"), EXIT_INPUT, "is a folder"),
        (NotADirectoryError(errno.ENOTDIR, "Not a directory", "/data/f/x"), EXIT_INPUT, "is a file, not a folder"),
        (FileNotFoundError(errno.ENOENT, "No such file", "/nope"), EXIT_INPUT, "no such file"),
        (OSError("Unable to open file (file signature not found)"), EXIT_INPUT, "HDF5"),
        (
            RuntimeError("Can't decrement id ref count (unable to extend file, errno = 28, error message = 'x')"),
            EXIT_ENVIRONMENT,
            "full",
        ),
    ],
)
def test_every_os_error_is_a_sentence_with_its_exit_status(exc, status, words, monkeypatch, capsys):
    assert explain(exc)[1] == status
    monkeypatch.setattr("shapeclone.cli.cmd_plugins", lambda args: (_ for _ in ()).throw(exc))
    got, err = run_cli(capsys, "plugins")
    assert got == status and words in err and err.count("\n") == 1
    if getattr(exc, "filename", None):
        assert err.startswith(f"shapeclone: {exc.filename}: ")


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    def boom(args):
        raise TypeError("unsupported operand")

    monkeypatch.setattr("shapeclone.cli.cmd_plugins", boom)
    status, err = run_cli(capsys, "plugins")
    assert status == EXIT_ENVIRONMENT and err.count("\n") == 1
    assert "internal error: TypeError: unsupported operand; rerun with --debug" in err
    with pytest.raises(TypeError):
        main(["--debug", "plugins"])
    with pytest.raises(TypeError):
        main(["plugins", "--debug"])


# -- resources -------------------------------------------------------------------------------
def test_a_count_needing_petabytes_is_refused_at_once(tmp_path, capsys):
    status, err = run_cli(
        capsys,
        "run",
        "--set",
        "clone.count=1000000000000",
        "--set",
        "clone.levelset_resolution=45",
        "--set",
        f"output={tmp_path / 'out'}",
    )
    assert status == EXIT_ENVIRONMENT
    assert "not enough resources: disk: the clones need about" in err and "PiB" in err and "lower clone.count" in err
    assert not (tmp_path / "out").exists()


def test_a_grid_this_machine_cannot_hold_is_refused_with_the_estimate(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(resources, "available_memory", lambda: 4 * 2**30)
    argv = ["run", "--set", "clone.levelset_resolution=512", "--set", "clone.workers=1", "--set", f"output={tmp_path / 'o'}"]
    status, err = run_cli(capsys, *argv)
    assert status == EXIT_ENVIRONMENT
    need = resources.clone_memory_bytes(512, 1) + resources.WORKER_BASE_BYTES
    assert f"memory: the run needs about {resources.human(need)}, this machine has 4 GiB available" in err
    assert 6 * 2**30 < need < 8 * 2**30  # 512³ points at 50 B each, plus two processes


def test_the_estimates_scale_with_the_grid_and_count():
    assert resources.clone_store_bytes(45) == pytest.approx(3.1 * 45**3 + 23_000, abs=8)
    assert resources.clone_store_bytes(90, with_mesh=False) - 8_000 == pytest.approx(
        8 * (resources.clone_store_bytes(45, False) - 8_000), rel=1e-5
    )
    assert resources.clone_memory_bytes(90, 2) == 2 * resources.clone_memory_bytes(90, 1)
    assert resources.human(1536) == "1.5 KiB" and resources.human(3 * 2**50) == "3 PiB"


def test_regridding_parents_beyond_memory_is_refused(monkeypatch):
    from shapeclone.population import Population
    from shapeclone.testing import kit_shapes

    monkeypatch.setattr(resources, "available_memory", lambda: 2**30)
    with pytest.raises(ResourceError, match=r"measuring 3 parents on 512³ grids needs about 6 GiB, this machine has 1 GiB"):
        Population(shapes=kit_shapes(3)).on_grid(512)


# -- degenerate data ---------------------------------------------------------------------------
def test_rounding_noise_is_constant_not_a_correlation():
    rng = np.random.default_rng(1)
    x = 0.731 + rng.normal(0, 1e-16, 50)  # identical parents measured at different positions
    y = 2.5 + rng.normal(0, 1e-15, 50)
    z = rng.normal(size=50)
    assert constant_columns(np.column_stack([x, y, z])).tolist() == [True, True, False]
    R = DNA({"x": x, "y": y, "z": z}).correlation()
    assert np.isnan(R[0, 1]) and np.isnan(R[0, 2]) and R[2, 2] == 1.0


def test_identical_parents_give_constant_notes_and_no_correlation():
    from shapeclone.report import compare

    rng = np.random.default_rng(2)
    same = {"x": 0.5 + rng.normal(0, 1e-16, 30), "y": 3.0 + rng.normal(0, 1e-15, 30), "z": rng.normal(size=30)}
    other = {"x": rng.normal(size=30), "y": rng.normal(size=30), "z": rng.normal(size=30)}
    comp = compare(DNA(same), DNA(other), n_boot=50, rng=0)
    assert comp.correlation_columns == [] and comp.correlation == {}
    assert "x: left out of the correlation matrices (constant in parents): no correlation" in comp.notes
    assert "y: left out of the correlation matrices (constant in parents): no correlation" in comp.notes


def _copula_dna(n: int, rng: np.random.Generator, constant: str | None = None) -> DNA:
    a = rng.uniform(2, 3, n)
    b = a * rng.uniform(0.6, 0.9, n)
    c = b * rng.uniform(0.5, 0.9, n)
    cols = {"a": a, "b": b, "c": c, "elongation": b / a, "flatness": c / b, "roundness": rng.uniform(0.3, 0.8, n)}
    cols["aspect_ratio"] = c / a
    cols["equivalent_diameter"] = 0.8 * np.cbrt(a * b * c) * rng.uniform(0.95, 1.0, n)
    cols["volume_surface_ratio"] = cols["equivalent_diameter"] / 6.2 * rng.uniform(0.95, 1.0, n)
    if constant:
        cols[constant] = np.full(n, cols[constant][0]) + rng.normal(0, 1e-17, n)
    return DNA(cols)


@pytest.mark.parametrize("name", ["gaussian_copula", "gsc_histogram"])
def test_samplers_state_and_enforce_their_minimum_of_parents(name, rng):
    from shapeclone import registry

    sampler = registry.create("samplers", name)
    assert sampler.min_parents == 3
    dna = _copula_dna(2, rng)
    with pytest.raises(InputError, match=rf"^{name}: needs at least 3 parents to learn their joint distribution, got 2"):
        sampler.fit(dna)


def test_the_copula_refuses_identical_parents(rng):
    from grains.sampling.copula import GaussianCopulaSampler

    row = _copula_dna(1, rng)
    dna = DNA({k: np.repeat(v, 20) + rng.normal(0, 1e-16, 20) * v[0] for k, v in row.columns.items()})
    with pytest.raises(InputError, match=r"the parents do not vary in any drawn column .*every clone would be the same"):
        GaussianCopulaSampler().fit(dna)


def test_the_copula_draws_a_constant_column_as_its_value_uncorrelated(rng, caplog):
    from grains.sampling.copula import GaussianCopulaSampler

    dna = _copula_dna(40, rng, constant="roundness")
    with caplog.at_level(logging.WARNING, logger="grains.sampling._common"):
        s = GaussianCopulaSampler().fit(dna)
    assert s.constant_columns_ == ["roundness"]
    assert any("roundness are constant over the 40 parents" in r.getMessage() for r in caplog.records)
    j = s.columns_.index("roundness")
    assert np.count_nonzero(s.correlation_[j]) == 1  # only the diagonal
    draws = s.sample(200, np.random.default_rng(0))["roundness"]
    assert np.ptp(draws) <= 1e-12 * abs(dna["roundness"][0])


def test_non_finite_dna_rows_are_named(rng):
    from grains.sampling.copula import GaussianCopulaSampler

    dna = _copula_dna(10, rng)
    cols = dict(dna.columns)
    cols["roundness"] = cols["roundness"].copy()
    cols["roundness"][[3, 7]] = [np.nan, np.inf]
    with pytest.raises(InputError, match=r"roundness contain NaN or infinity in 2 of 10 parents \(3, 7\)"):
        GaussianCopulaSampler().fit(DNA(cols))


def test_compare_names_the_rows_it_drops(tmp_path):
    from shapeclone.report import compare

    a = DNA({"x": [1.0, np.nan, 3.0, 4.0, 2.0]}, ids=["g0", "g1", "g2", "g3", "g4"])
    b = DNA({"x": [1.0, 2.0, 3.0, np.inf]})
    notes = compare(a, b, n_boot=20, rng=0).notes
    assert "x: dropped 1 non-finite values in parents (rows g1), 1 in clones (rows 3)" in notes


@pytest.mark.parametrize("bad, words", [(np.nan, "(1 NaN)"), (np.inf, "(1 +inf)"), (-np.inf, "(1 -inf)")])
def test_a_scan_with_non_finite_voxels_is_refused_naming_count_and_first(tmp_path, bad, words):
    import tifffile

    from grains.sources.xrct import XRCTSource

    vol = np.full((12, 12, 12), 10.0, np.float32)
    vol[4:8, 4:8, 4:8] = 200.0
    vol[2, 3, 5] = bad
    path = tmp_path / "scan.tif"
    tifffile.imwrite(path, vol)
    with pytest.raises(InputError) as exc:
        XRCTSource(path=str(path)).load()
    assert str(exc.value).startswith(
        f"{path}: 1 of 1728 voxels are not finite {words}, the first at index (2, 3, 5); replace them"
    )


# -- plugins, as a real installed distribution ---------------------------------------------------
@pytest.mark.slow  # a whole extract in a subprocess
def test_a_clashing_installed_plugin_leaves_a_run_working_with_one_warning(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "clash_plugin_mod.py").write_text("import sys\nsys.exit(4)\n")
    dist = site / "clash_plugin-0.2.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: clash-plugin\nVersion: 0.2\n")
    (dist / "entry_points.txt").write_text(
        "[shapeclone.descriptors]\nroundness = clash_plugin_mod:Roundness\nexits = clash_plugin_mod:Thing\n"
    )
    config = tiny_config(tmp_path)
    config.write_text(config.read_text().replace("[volume_surface]", "[volume_surface, roundness]"))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(
        [sys.executable, "-m", "shapeclone", "extract", str(config), "--no-progress"], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    warned = [line for line in proc.stderr.splitlines() if "clash-plugin" in line]
    assert len(warned) == 1 and "descriptors.roundness from clash-plugin 0.2" in warned[0] and "taken by shapeclone" in warned[0]
    assert "Traceback" not in proc.stderr and (tmp_path / "out" / "parents_dna.csv").exists()
    header = (tmp_path / "out" / "parents_dna.csv").read_text().splitlines()[0]
    assert "roundness" in header  # the bundled roundness measured it


# -- what benchmarks/fuzz_loaders.py found ------------------------------------------------------
def test_a_top_level_key_that_is_not_text_is_a_config_error(tmp_path):
    from shapeclone.config import validate

    path = tmp_path / "c.yaml"
    path.write_text("1: x\nparents: {name: xrct}\ndescriptors: [volume_surface]\n")
    with pytest.raises(ConfigError, match=r"^1: a top-level key must be a section name \(text\), got int$"):
        validate(read_yaml(path))


@pytest.mark.parametrize(
    "content, message",
    [
        (b"\x8aid,x\n1,2\n", "not a UTF-8 text table (byte 0x8a at offset 0)"),
        (b"\n1,2\n", "line 1, the header, is empty"),
        (b"id,x [L],x [L]\na,1,2\n", "column(s) 'x' appear twice in the header"),
    ],
)
def test_a_table_compare_cannot_read_is_one_sentence(tmp_path, capsys, content, message):
    table = tmp_path / "t.csv"
    table.write_bytes(content)
    status, err = run_cli(capsys, "compare", str(table), str(table), "-o", str(tmp_path / "cmp"))
    assert status == EXIT_INPUT and f"{table}: {message}" in err


def _read_in_child(path: Path, limit: float = 20.0) -> str:
    """What reading a store gives ('ok', 'refused' or the escaping exception), in a forked process: libhdf5 may loop."""
    import multiprocessing as mp

    from shapeclone.errors import ShapeCloneError
    from shapeclone.io.store import read_population

    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)

    def run() -> None:
        try:
            read_population(path)
            send.send("ok")
        except ShapeCloneError:
            send.send("refused")
        except Exception as exc:
            send.send(f"{type(exc).__name__}: {exc}")

    proc = ctx.Process(target=run)
    proc.start()
    answer = recv.recv() if recv.poll(limit) else "no answer"
    proc.kill()
    proc.join()
    return answer


def test_a_store_damaged_anywhere_in_its_metadata_is_refused_not_a_traceback(tmp_path):
    """Every 1 KiB step of the first 8 KiB (superblock, headers, attributes) zeroed or flipped in turn."""
    from shapeclone.geometry.levelset import LevelSet
    from shapeclone.io.store import StoreWriter
    from shapeclone.shape import Shape

    store = tmp_path / "s.h5"
    grid = np.linspace(-1, 1, 10)
    phi = np.sqrt(sum(g**2 for g in np.meshgrid(grid, grid, grid, indexing="ij"))) - 0.7
    with StoreWriter(store, with_mesh=False, attrs={"units": {"x": "L"}}) as w:
        for i in range(2):
            w.append(
                Shape(levelset=LevelSet(phi, np.zeros(3), grid[1] - grid[0]), meta={"descriptors": {"x": i}}, validate=False)
            )
    clean = store.read_bytes()
    answers = {}
    for at in range(0, min(len(clean), 8192), 1024):
        for how in ("zero", "flip"):
            data = bytearray(clean)
            data[at : at + 64] = bytes(64) if how == "zero" else bytes(b ^ 0xFF for b in data[at : at + 64])
            damaged = tmp_path / f"d{at}{how}.h5"
            damaged.write_bytes(bytes(data))
            answers[(at, how)] = _read_in_child(damaged)
    escaped = {k: v for k, v in answers.items() if v not in ("ok", "refused", "no answer")}
    assert not escaped
    assert sum(v == "refused" for v in answers.values()) >= 2  # the superblock and headers are in this range


@pytest.mark.slow  # a whole extract in a subprocess
def test_a_file_size_limit_is_one_sentence_from_a_real_process(tmp_path):
    """``ulimit -f``: the store's write fails with EFBIG (Python ignores SIGXFSZ); exit 1, no traceback."""
    config = tiny_config(tmp_path)
    script = f"ulimit -f 64; exec {sys.executable} -m shapeclone extract {config} --no-progress"
    proc = subprocess.run(["bash", "-c", script], capture_output=True, text=True)
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(f"shapeclone: {tmp_path / 'out' / 'parents.h5'}: cannot write shape") and "(File too large)" in last
    assert (
        "(the file grew past the largest this process may write (ulimit -f): raise the limit, then `shapeclone run --resume`"
        in last
    )
    # the command leaves without the interpreter's teardown, where libhdf5 would flush the failed file and crash
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr
