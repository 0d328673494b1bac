"""Provenance (`ridechaos info`): every output records the package version, the command line, the
configuration hash and the full configuration; equal inputs give byte-identical data."""

import json

import numpy as np
import pytest
import xarray as xr

from ridechaos import __version__
from ridechaos.cli import main
from ridechaos.config import load_config


def _info(capsys, path):
    capsys.readouterr()
    assert main(["info", str(path), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_output_records_its_provenance(tmp_path, capsys):
    sets = ["road.frequency=3.1", "vehicle.mb=1200"]
    out = tmp_path / "run.nc"
    assert main(["-q", "simulate", "--periods", "20", "--set", sets[0], "--set", sets[1], "--out", str(out)]) == 0
    prov = _info(capsys, out)
    cfg = load_config(None, sets)
    assert prov["ridechaos_version"] == __version__
    assert prov["config_digest"] == cfg.digest()
    assert "simulate" in prov["command_line"]
    # the recorded configuration is the full one: it loads back to the same hash
    toml = tmp_path / "back.toml"
    toml.write_text(prov["config_toml"])
    assert load_config(toml).digest() == cfg.digest()


@pytest.mark.filterwarnings("ignore:Consolidated metadata")
def test_map_store_records_its_provenance(tmp_path, capsys):
    store = tmp_path / "m.zarr"
    assert main(["-q", "map", "--x", "road.frequency=3,4", "--y", "road.amplitude=0.05", "--periods", "16",
                 "--transient", "4", "--store", str(store)]) == 0
    prov = _info(capsys, store)
    assert prov["config_digest"] == load_config().digest() and "map" in prov["command_line"]


def test_info_bad_input(tmp_path, capsys):
    (tmp_path / "junk.nc").write_text("not netcdf")
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(tmp_path / "foreign.nc", engine="h5netcdf")
    assert main(["info", str(tmp_path / "missing.nc")]) == 2
    assert main(["info", str(tmp_path / "junk.nc")]) == 2
    assert main(["info", str(tmp_path / "foreign.nc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("error: FILE:") for e in err)
    assert "does not exist" in err[0] and "not a readable" in err[1] and "not written by ridechaos" in err[2]


def test_equal_inputs_give_byte_identical_data(tmp_path):
    """Two runs of the same command: every data variable and coordinate identical byte for byte."""
    paths = [tmp_path / "a.nc", tmp_path / "b.nc"]
    for p in paths:
        assert main(["-q", "simulate", "--periods", "30", "--set", "road.frequency=4.2", "--out", str(p)]) == 0
    a, b = (xr.open_dataset(p, engine="h5netcdf") for p in paths)
    assert set(a.variables) == set(b.variables) and len(a.data_vars) > 5
    for name in a.variables:
        assert a[name].values.tobytes() == b[name].values.tobytes(), name


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Consolidated metadata")
def test_map_is_byte_identical_across_thread_counts(tmp_path):
    """The same map computed with 1 and with 2 numba threads (separate processes): identical stores."""
    import os
    import subprocess
    import sys

    stores = []
    for threads in ("1", "2"):
        store = tmp_path / f"m{threads}.zarr"
        env = dict(os.environ, NUMBA_NUM_THREADS=threads)
        r = subprocess.run([sys.executable, "-m", "ridechaos.cli", "-q", "map", "--x", "road.frequency=3:5:6", "--y",
                            "road.amplitude=0.04:0.08:3", "--quantity", "regime,lle,max_abs_x_b", "--periods", "30",
                            "--transient", "20", "--chunk", "4", "--store", str(store)], env=env, capture_output=True,
                           text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-2000:]
        stores.append(xr.open_zarr(store))
    a, b = stores
    for name in ("regime", "lle", "max_abs_x_b", "done"):
        assert a[name].values.tobytes() == b[name].values.tobytes(), name


@pytest.mark.slow
def test_commands_are_byte_identical_across_thread_counts(tmp_path):
    """simulate, sweep, lyapunov, control and robustness run with 1 and with 2 numba threads (separate
    processes): every data variable of every output identical byte for byte."""
    import os
    import subprocess
    import sys

    fast = ["--set", "solver.steps_per_period=100"]
    commands = {
        "simulate": ["simulate", "--periods", "50", "--set", "road.frequency=4.2"],
        "sweep": ["sweep", "--set", "sweep.num=6", "--set", "sweep.transient_periods=10",
                  "--set", "sweep.record_periods=10"],
        "lyapunov": ["lyapunov", "--periods", "60", "--transient", "10", "--spectrum"],
        "control": ["control", "--controller", "fuzzy-sliding-delayed", "--set", "control.on_periods=10",
                    "--set", "control.periods=20"],
        "robustness": ["robustness", "--samples", "3", "--no-fullcar", "--no-lle", "--set", "control.on_periods=10",
                       "--set", "control.periods=20"],
    }
    script = ("import sys, json; from ridechaos.cli import main; cmds = json.loads(sys.argv[1]); "
              "sys.exit(max(main(['-q', *a, '--out', sys.argv[2] + '/' + k + '.nc']) for k, a in cmds.items()))")
    for threads in ("1", "2"):
        d = tmp_path / threads
        d.mkdir()
        env = dict(os.environ, NUMBA_NUM_THREADS=threads)
        cmds = {k: [*a, *fast] for k, a in commands.items()}
        r = subprocess.run([sys.executable, "-c", script, json.dumps(cmds), str(d)], env=env, capture_output=True,
                           text=True, timeout=1200)
        assert r.returncode == 0, r.stderr[-2000:]
    for name in commands:
        a, b = (xr.open_dataset(tmp_path / t / f"{name}.nc", engine="h5netcdf") for t in ("1", "2"))
        assert len(a.data_vars) > 0
        for v in a.variables:
            assert a[v].values.tobytes() == b[v].values.tobytes(), (name, v)


def test_report_stage_key_follows_the_source_code(tmp_path, monkeypatch):
    """A report stage computed by other code is not reused: its cache key holds the digest of the package's
    sources (pure-Python files included) and the versions of the numerical dependencies."""
    import shutil
    from pathlib import Path

    import ridechaos
    from ridechaos import default_config, io, report
    from ridechaos._digest import code_digest

    root = tmp_path / "ridechaos"
    shutil.copytree(Path(ridechaos.__file__).parent, root, ignore=shutil.ignore_patterns("__pycache__"))
    assert code_digest(root) == io.CODE_DIGEST  # the same sources: the same digest
    with open(root / "plots.py", "a") as f:  # pure Python, outside every kernel
        f.write("\n# edited\n")
    edited = code_digest(root)
    assert edited != io.CODE_DIGEST
    cfg = default_config()
    before = report.stage_key(cfg, "quick", "modes")
    monkeypatch.setattr(io, "CODE_DIGEST", edited)
    assert report.stage_key(cfg, "quick", "modes") != before
    monkeypatch.undo()
    monkeypatch.setattr(report, "_dependency_versions", lambda: {"numpy": "0.0"})
    assert report.stage_key(cfg, "quick", "modes") != before


def test_outputs_record_the_source_digest(tmp_path, capsys):
    from ridechaos import io

    out = tmp_path / "run.nc"
    assert main(["-q", "simulate", "--periods", "5", "--out", str(out)]) == 0
    assert _info(capsys, out)["code_digest"] == io.CODE_DIGEST
