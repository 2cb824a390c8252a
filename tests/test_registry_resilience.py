"""A broken or clashing plugin disables itself, not the host (registry discovery with fake entry points)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import textwrap

import pytest

from shapeclone import registry
from shapeclone.errors import ConfigError

MODULES = {
    "fake_plugins_ok": """
        from shapeclone import Descriptor

        class Roundness(Descriptor):
            '''A third party's roundness.'''
            columns = {"roundness": "-"}

            def compute(self, shape):
                return {"roundness": 1.0}

        class Half(Descriptor):
            '''Declares compute but leaves it abstract.'''
            columns = {"half": "-"}

        not_a_class = 3
    """,
    "fake_plugins_exit": "import sys\nsys.exit(3)\n",
    "fake_plugins_raise": "raise ImportError('needs libfoo.so')\n",
}


class _Dist:
    def __init__(self, name: str, version: str = "1.0") -> None:
        self.metadata, self.version = {"Name": name}, version


class _EP:
    def __init__(self, name: str, value: str, package: str) -> None:
        self.name, self.value, self.dist = name, value, _Dist(package)


@pytest.fixture
def fake_plugins(tmp_path, monkeypatch):
    """Install fake plugin modules and add ``(group, name, value, package)`` entry points beside the real ones."""
    for module, code in MODULES.items():
        (tmp_path / f"{module}.py").write_text(textwrap.dedent(code))
    monkeypatch.syspath_prepend(str(tmp_path))
    real = registry.entry_points
    extra: list[tuple[str, str, str, str]] = []

    def entry_points(group):
        return list(real(group=group)) + [_EP(n, v, p) for g, n, v, p in extra if g == group]

    monkeypatch.setattr(registry, "entry_points", entry_points)
    registry.refresh()
    yield extra
    registry.refresh()


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "shapeclone.registry" and r.levelno == logging.WARNING]


def test_a_clash_with_a_bundled_name_disables_the_newcomer_only(fake_plugins, caplog):
    fake_plugins.append(("shapeclone.descriptors", "roundness", "fake_plugins_ok:Roundness", "aaa-roundness"))
    import yaml

    from grains.descriptors.roundness import WadellRoundness
    from shapeclone.config import default_config_path, validate

    assert registry.get("descriptors", "roundness") is WadellRoundness
    assert len(validate(yaml.safe_load(default_config_path().read_text())).stages["descriptors"]) == 8
    assert _warnings(caplog) == [
        "shapeclone: plugin descriptors.roundness from aaa-roundness 1.0 (fake_plugins_ok:Roundness) "
        "disabled: the name descriptors.roundness is taken by shapeclone (grains.descriptors.roundness:WadellRoundness)"
    ]
    assert [(i.package, r.startswith("the name")) for i, r in registry.disabled("descriptors")] == [("aaa-roundness", True)]


def test_between_two_other_packages_the_first_by_name_keeps_it(fake_plugins, caplog):
    fake_plugins += [
        ("shapeclone.descriptors", "shared", "fake_plugins_ok:Half", "zeta-plugins"),
        ("shapeclone.descriptors", "shared", "fake_plugins_ok:Roundness", "Alpha-plugins"),
    ]
    assert registry.available("descriptors")["shared"].package == "Alpha-plugins"
    assert "zeta-plugins" in _warnings(caplog)[0]


def test_a_plugin_exiting_on_import_leaves_the_plugins_command_working(fake_plugins, capsys, caplog):
    fake_plugins += [
        ("shapeclone.descriptors", "exits", "fake_plugins_exit:Thing", "exit-plugin"),
        ("shapeclone.descriptors", "raises", "fake_plugins_raise:Thing", "raise-plugin"),
    ]
    from shapeclone.cli import main

    assert main(["plugins", "--kind", "descriptors"]) == 0
    out = capsys.readouterr().out
    assert "roundness" in out and "compactness" in out
    assert (
        "ERROR: plugin descriptors.exits from exit-plugin 1.0 (fake_plugins_exit:Thing) is disabled: cannot be loaded: "
        "SystemExit: 3" in out
    )
    assert "raise-plugin 1.0 (fake_plugins_raise:Thing) is disabled: cannot be loaded: ImportError: needs libfoo.so" in out
    with pytest.raises(ConfigError, match=r"^descriptors\.2: plugin descriptors\.exits from exit-plugin .* SystemExit: 3$"):
        registry.get("descriptors", "exits", path="descriptors.2")
    assert sum("exit-plugin" in w for w in _warnings(caplog)) == 1  # warned once, however often it is asked for


@pytest.mark.parametrize(
    "name, value, reason",
    [
        ("half", "fake_plugins_ok:Half", "does not implement compute"),
        ("number", "fake_plugins_ok:not_a_class", "is not a Descriptor subclass"),
        ("module_only", "fake_plugins_ok", "malformed entry point"),
        ("bad name!", "fake_plugins_ok:Roundness", "malformed entry point"),
    ],
)
def test_an_invalid_entry_point_is_disabled_with_the_reason(fake_plugins, name, value, reason):
    fake_plugins.append(("shapeclone.descriptors", name, value, "odd-plugin"))
    row = next(r for r in registry.list_plugins() if r["name"] == name)
    assert row["package"] == "odd-plugin" and reason in row["error"]
    assert "volume_surface" in registry.available("descriptors")


def test_a_real_installed_broken_plugin_does_not_break_the_cli(tmp_path):
    """A dist-info on sys.path, as pip would install it: one module exits on import, one clashes."""
    (tmp_path / "fake_plugins_exit.py").write_text(MODULES["fake_plugins_exit"])
    dist = tmp_path / "broken_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[shapeclone.descriptors]\nexits = fake_plugins_exit:Thing\nroundness = fake_plugins_exit:Other\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(
        [sys.executable, "-m", "shapeclone", "plugins", "--kind", "descriptors"], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert (
        "exits" in proc.stdout
        and "SystemExit: 3" in proc.stdout
        and "grains.descriptors.roundness:WadellRoundness" in proc.stdout
    )
    assert (
        "descriptors.roundness from broken-plugin 0.1 (fake_plugins_exit:Other) disabled: the name descriptors.roundness is "
        "taken by shapeclone" in proc.stderr
    )
