"""Plugin discovery through real entry points; YAML validation errors with exact messages."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import shapeclone
from shapeclone import registry
from shapeclone.config import apply_overrides, default_config_path, validate
from shapeclone.errors import ConfigError, UnknownPluginError
from shapeclone.interfaces import KINDS, Descriptor


def test_every_declared_grain_plugin_is_discovered_with_its_package():
    found = {k: registry.available(k) for k in KINDS}
    assert {"xrct", "labelled", "mesh_folder", "store"} <= set(found["sources"])
    assert {"principal_lengths", "roundness", "node_radii", "volume_surface"} <= set(found["descriptors"])
    assert {"gsc_histogram", "gaussian_copula"} <= set(found["samplers"])
    assert "spherical_mesh" in found["embryos"] and "laplacian" in found["polishers"]
    assert {"volume_surface", "diameter"} <= set(found["quality_controls"])
    assert "yade_triaxial" in found["simulators"]
    assert found["descriptors"]["roundness"].package == "shapeclone"


def test_plugin_from_plugins_folder_is_found_and_works():
    info = registry.available("descriptors")["compactness"]
    assert info.package == "shapeclone-compactness"
    cls = registry.get("descriptors", "compactness")
    assert issubclass(cls, Descriptor)
    import trimesh

    sphere = shapeclone.Shape(mesh=trimesh.creation.icosphere(5, 1.0))
    assert abs(cls().compute(sphere)["compactness"] - 1.0) < 2e-3  # 36 pi V^2 / A^3 = 1 for a sphere
    assert abs(shapeclone.create("descriptors", "compactness", power=3).compute(sphere)["compactness"] - 1.0) < 1e-3


def test_misspelt_name_lists_close_matches():
    with pytest.raises(UnknownPluginError) as exc:
        registry.get("descriptors", "roundnes", path="descriptors.3")
    assert str(exc.value) == "descriptors.3: unknown descriptor 'roundnes'; did you mean 'roundness'?"


def test_core_does_not_import_grains():
    code = "import sys, shapeclone, shapeclone.pipeline, shapeclone.cli, shapeclone.cloning, shapeclone.io.store; print('grains' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def test_plugins_command_lists_params(capsys):
    from shapeclone.cli import main

    assert main(["plugins", "--kind", "embryos"]) == 0
    out = capsys.readouterr().out
    assert "spherical_mesh" in out and "azimuthal_zones" in out


def _default() -> dict:
    return yaml.safe_load(default_config_path().read_text())


def test_default_config_validates():
    run = validate(_default())
    assert run.stages["embryo"].params.azimuthal_zones == 28
    assert len(run.stages["descriptors"]) == 8


@pytest.mark.parametrize(
    "override,message",
    [
        ("embryo.azimuthal_zones=2", "embryo.azimuthal_zones: must be >= 4, got 2"),
        ("clone.count=0", "clone.count: must be >= 1, got 0"),
        ("clone.colour=red", "clone.colour: unknown key"),
        (
            "embryo.polar_zones=many",
            "embryo.polar_zones: Input should be a valid integer, unable to parse string as an integer, got 'many'",
        ),
        ("sampler.name=gaussian_copla", "sampler: unknown sampler 'gaussian_copla'; did you mean 'gaussian_copula'?"),
    ],
)
def test_validation_errors_name_the_path(override, message):
    with pytest.raises(ConfigError) as exc:
        validate(apply_overrides(_default(), [override]))
    assert message in exc.value.problems


def test_unreached_patience_travels_from_the_config_and_is_bounded_by_one_target_set():
    from shapeclone.pipeline import Pipeline

    run = validate(
        apply_overrides(
            _default(), ["clone.require_polish_target=true", "clone.attempts_per_target=10", "clone.unreached_patience=3"]
        )
    )
    settings = Pipeline.from_config(run, progress=False).clone_settings
    assert (settings.require_polish_target, settings.attempts_per_target, settings.unreached_patience) == (True, 10, 3)
    with pytest.raises(ConfigError) as exc:
        validate(apply_overrides(_default(), ["clone.unreached_patience=3"]))
    assert any(
        p.startswith("clone: ") and "unreached_patience = 3" in p and "attempts_per_target = 1" in p for p in exc.value.problems
    )


def test_exhausted_targets_travels_from_the_config_and_needs_two_attempts_per_target():
    from shapeclone.pipeline import Pipeline

    run = validate(apply_overrides(_default(), ["clone.attempts_per_target=10", "clone.exhausted_targets=keep_nearest"]))
    assert Pipeline.from_config(run, progress=False).clone_settings.exhausted_targets == "keep_nearest"
    with pytest.raises(ConfigError) as exc:
        validate(apply_overrides(_default(), ["clone.exhausted_targets=keep_nearest"]))
    assert any(p.startswith("clone: ") and "attempts_per_target >= 2 (it is 1)" in p for p in exc.value.problems)
    with pytest.raises(ConfigError) as exc:
        validate(apply_overrides(_default(), ["clone.exhausted_targets=nearest"]))
    assert any("clone.exhausted_targets" in p and "keep_nearest" in p for p in exc.value.problems)


def test_cli_bad_config_exits_2_and_writes_nothing(tmp_path):
    cfg = _default()
    cfg["output"] = str(tmp_path / "out")
    cfg["embryo"]["azimuthal_zones"] = 2
    cfg["unknown_section"] = 1
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    proc = subprocess.run([sys.executable, "-m", "shapeclone", "run", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "unknown_section: unknown key" in proc.stderr
    assert not (tmp_path / "out").exists()
    cfg.pop("unknown_section")
    path.write_text(yaml.safe_dump(cfg))
    proc = subprocess.run([sys.executable, "-m", "shapeclone", "run", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "embryo.azimuthal_zones: must be >= 4, got 2" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_cli_missing_parents_file_exits_2_and_leaves_no_output_folder(tmp_path):
    from shapeclone.cli import main

    out = tmp_path / "out"
    code = main(["run", "--set", f"output={out}", "--set", f"parents.path={tmp_path / 'missing.tif'}", "--no-progress"])
    assert code == 2
    assert not out.exists()


def test_yaml_values_are_never_code(tmp_path):
    path = tmp_path / "evil.yaml"
    path.write_text("parents: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        from shapeclone.config import read_yaml

        read_yaml(path)
    with pytest.raises(ConfigError, match="parents: unknown source 'os:system'"):  # stages are chosen by registered name only
        validate(apply_overrides(_default(), ["parents.name=os:system"]))


def test_every_subcommand_help_has_an_example():
    for cmd in ([], ["run"], ["extract"], ["clone"], ["compare"], ["simulate"], ["plugins"], ["merge"]):
        out = subprocess.run([sys.executable, "-m", "shapeclone", *cmd, "--help"], capture_output=True, text=True)
        assert out.returncode == 0
        assert "example" in out.stdout


def test_benchmark_configs_validate():
    for path in sorted((Path(__file__).resolve().parents[1] / "benchmarks" / "configs").glob("*.yaml")):
        run = validate(yaml.safe_load(path.read_text()))
        # the default chain's configs follow the default run (the parents' scan voxel); the others pin 45³
        grid = "parents" if path.stem.endswith("-default") else 45
        assert run.stages["sampler"] is not None and run.config.clone.levelset_resolution == grid, path


def test_the_clone_settings_are_declared_once_and_the_config_section_extends_them():
    from shapeclone.cloning import CloneSettings
    from shapeclone.config import CloneSection

    assert issubclass(CloneSection, CloneSettings)
    own = set(CloneSection.__annotations__)  # the fields the config section adds
    assert own == {"first_clone", "workers", "scheduler", "store_meshes", "measure_parents_on_clone_grid"}
    assert not own & set(CloneSettings.model_fields) and len(CloneSettings.model_fields) == 9
    assert all(f.description for f in CloneSection.model_fields.values())


def test_pipeline_takes_the_validated_config_and_python_keywords_go_through_the_same_rules():
    from shapeclone.cloning import CloneSettings
    from shapeclone.config import RunConfig
    from shapeclone.pipeline import Pipeline

    run = validate(apply_overrides(_default(), ["clone.first_clone=7", "seed=11"]))
    pipe = Pipeline.from_config(run, progress=False)
    assert pipe.config is run.config and pipe.clone_settings is run.config.clone
    assert (pipe.seed, pipe.first_clone, pipe.workers, pipe.measure_grid, pipe.report_gallery) == (11, 7, 2, "parents", 5)
    s = run.stages
    kw = dict(
        source=s["source"],
        descriptors=s["descriptors"],
        sampler=s["sampler"],
        embryo=s["embryo"],
        polisher=s["polisher"],
        quality_controls=s["quality_controls"],
    )
    py = Pipeline(**kw, clone=CloneSettings(count=2, levelset_resolution=30), seed=5, report={"gallery": 0})
    assert isinstance(py.config, RunConfig) and (py.clone_settings.count, py.measure_grid, py.report_gallery) == (2, 30, 0)
    again = validate(yaml.safe_load(py.config_text))  # its config text re-runs: the same config, the same stages
    assert again.config == py.config and again.stages["embryo"].params == s["embryo"].params
    with pytest.raises(ConfigError, match="clone.count: must be >= 1, got 0"):
        Pipeline(**kw, clone={"count": 0})
    with pytest.raises(ConfigError, match="clone: Value error, unreached_patience = 3"):
        Pipeline(**kw, clone={"unreached_patience": 3})


def test_example_configs_validate():
    examples = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.yaml"))
    assert examples, "examples/*.yaml are missing"
    for path in examples:
        run = validate(yaml.safe_load(path.read_text()))
        assert run.stages["source"] is not None, path


def test_incomplete_plugin_fails_at_construction_naming_what_it_lacks():
    class NoCompute(Descriptor):
        columns = {"x": "-"}

    with pytest.raises(TypeError, match="abstract method compute"):
        NoCompute()
