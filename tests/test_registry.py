"""The plug-in declarations (ridechaos/registry.py): read from the files without importing them, checked."""

import subprocess
import sys

import pytest

from ridechaos import registry


@pytest.fixture
def fake_root(tmp_path, monkeypatch):
    (tmp_path / "control").mkdir()
    (tmp_path / "roads").mkdir()
    monkeypatch.setattr(registry, "_ROOT", tmp_path)
    registry.controllers.cache_clear()
    registry.roads.cache_clear()
    yield tmp_path
    registry.controllers.cache_clear()
    registry.roads.cache_clear()


def declare(root, name, text):
    (root / "control" / f"{name}.py").write_text(text)


def test_the_package_declares_every_controller_and_road_without_the_compiler():
    code = ("import sys; from ridechaos import registry; print(list(registry.controllers()), list(registry.roads()),"
            " 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    assert "'groundhook'" in out and "'chirp'" in out and out.strip().endswith("False")


@pytest.mark.parametrize("decl,fragment", [
    ('{"name": "x", "order": 1, "hooks": ["per_period"]}', "needs the design hook"),
    ('{"name": "x", "order": 1, "hooks": ["per_period", "design"], "fullcar": True}', "no per-period hook"),
    ('{"name": "x", "order": 1, "hooks": ["later"]}', "hooks must be"),
    ('{"name": "x", "order": 1, "colour": "red"}', "unknown fields"),
    ('{"name": "x", "order": 1, "keys": [("k", "complex", 0, "", "doc")]}', "kind 'complex'"),
    ('{"name": "x", "order": 1, "keys": [("k", "float", 0.0, "", "doc", "sometimes")]}', "check 'sometimes'"),
    ('{"name": "x", "order": int("1")}', "must be a Python literal"),
    ('{"name": "x", "order": 1, "metrics": ["comfort"]}', "metrics must be"),
    ('{"name": "x", "order": 1, "hooks": ["lane_law", "switch_on"]}', "a lane law has no states, force history or switch-on"),
    ('{"name": "x", "order": 1, "hooks": ["lane_law"], "states": [["z", "m"]]}', "a lane law has no states"),
])
def test_a_bad_declaration_is_refused_naming_the_file(fake_root, decl, fragment):
    declare(fake_root, "bad", f"CONTROLLER = {decl}\n")
    with pytest.raises(ValueError, match=fragment) as e:
        registry.controllers()
    assert "bad.py" in str(e.value)


def test_a_name_declared_twice_is_refused(fake_root):
    declare(fake_root, "a", 'CONTROLLER = {"name": "x", "order": 1}\n')
    declare(fake_root, "b", 'CONTROLLER = {"name": "x", "order": 2}\n')
    with pytest.raises(ValueError, match="declared twice"):
        registry.controllers()


def test_an_unknown_name_is_a_one_line_config_error(fake_root):
    declare(fake_root, "a", 'CONTROLLER = {"name": "alpha", "order": 1}\n')
    with pytest.raises(registry.ConfigError, match=r"--controller: 'beta' is not one of alpha"):
        registry.controller("beta")


def test_the_eq13_bound_is_computed_for_the_laws_that_declare_it():
    """The three sliding laws declare the eq. (13) bound (metrics.control_metrics adds it by this declaration;
    tests/test_control.py checks that a sliding run reports it)."""
    declared = {n for n, d in registry.controllers().items() if "gain_bound_eq13" in d.metrics}
    assert declared == {"sliding-delayed", "fuzzy-sliding-delayed", "fuzzy-sliding-ni"}
