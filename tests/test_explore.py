"""The explorer's computations (explore/compute.py) and the static explorer page (report/explorer.py), without a
browser: tests/test_browser.py drives both in Chromium."""

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.errors import ConfigError


def test_detail_is_the_simulate_command(tmp_path):
    """The detail's run is what `ridechaos simulate --config explore.toml --periods 200 --stride S` runs: its
    exported TOML, read back by the command, gives the same trajectory bit for bit."""
    import xarray as xr

    from ridechaos.cli import main
    from ridechaos.explore.compute import DETAIL_PERIODS, detail, stride_of

    cfg = rc.default_config().replace({"road.frequency": 4.13, "control.kind": "passive"})
    d = detail(cfg)
    assert d.success and d.regime == "periodic-2"  # just past the period doubling at 4.101 Hz
    assert d.t.size == DETAIL_PERIODS * cfg.solver.steps_per_period // stride_of(cfg) + 1
    (tmp_path / "explore.toml").write_text(cfg.to_toml())
    assert main(["simulate", "--config", str(tmp_path / "explore.toml"), "--periods", str(DETAIL_PERIODS),
                 "--stride", str(stride_of(cfg)), "--out", str(tmp_path / "run.nc"), "-q"]) == 0
    ran = xr.load_dataset(tmp_path / "run.nc")
    mine = d.to_dataset()
    for v in mine.data_vars:
        assert np.array_equal(ran[v].values, mine[v].values, equal_nan=True), v
    assert "ridechaos simulate --config explore.toml" in d.command()


def test_detail_regimes_across_the_doubling():
    """The classifier's label from the detail's own samples: period 1 below the doubling at 4.101 Hz, period 2
    just above it, chaos at 4.15 Hz (default car, from rest, 200 periods; the labels the sweep gives there)."""
    from ridechaos.explore.compute import detail

    cfg = rc.default_config().replace({"control.kind": "passive"})
    got = {f: detail(cfg.replace({"road.frequency": f})).regime for f in (4.0, 4.13, 4.15)}
    assert got == {4.0: "periodic-1", 4.13: "periodic-2", 4.15: "chaotic"}


@pytest.mark.slow  # 30 s cold; the browser stage drives the explorer end to end
def test_overview_and_open(tmp_path):
    """The computed orbit diagram has one point per sample and value (period 1 at 3.6 Hz: its samples agree, chaos
    at 4.2 Hz: they spread);
    a sweep file and a map store open as overviews; anything else is refused."""
    from ridechaos.cli import main
    from ridechaos.explore.compute import open_overview, overview

    ov = overview(rc.default_config(), "road.frequency", 3.6, 4.2, 7, transient=200, record=8)
    assert ov.x.shape == (7,) and ov.y.shape == (7, 8)
    # a (slowly settling) period-1 response at 3.6 Hz, the chaotic one at 4.2 Hz
    assert np.ptp(ov.y[0]) < 1e-3 * np.max(np.abs(ov.y[0])) and np.ptp(ov.y[-1]) > 0.1 * np.max(np.abs(ov.y[-1]))
    assert main(["sweep", "--set", "sweep.fmin=3", "--set", "sweep.fmax=4", "--set", "sweep.num=5", "--set",
                 "sweep.transient_periods=10", "--set", "sweep.record_periods=5", "--out", str(tmp_path / "s.nc"),
                 "-q"]) == 0
    s = open_overview(tmp_path / "s.nc")
    assert s.key == "road.frequency" and s.x.size == 5 and s.y.shape == (5, 2) and s.source.startswith("sweep")
    (tmp_path / "bad.nc").write_text("not netcdf")
    with pytest.raises(ConfigError, match="--open"):
        open_overview(tmp_path / "bad.nc")
    with pytest.raises(ConfigError, match="does not exist"):
        open_overview(tmp_path / "missing.nc")


def test_explore_command_bad_input(capsys):
    from ridechaos.cli import main

    assert main(["explore", "--port", "0", "--no-browser"]) == 2
    assert main(["explore", "--points", "1", "--no-browser"]) == 2
    assert main(["explore", "--open", "/nonexistent.nc", "--no-browser"]) == 2
    assert main(["explore", "--set", "road.kind=bump", "--no-browser"]) == 2
    assert main(["explore", "--key", "vehicle.mb", "--no-browser"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and "--port" in err[0] and "--points" in err[1] and "--open" in err[2]
    assert "road.kind" in err[3] and "--key" in err[4]


def test_explorer_config_from_inputs():
    """The inputs make a configuration; a bad extra line is a one-line ConfigError naming it."""
    pytest.importorskip("panel")
    from ridechaos.explore.app import Explorer

    ex = Explorer(rc.default_config(), autorun=False)
    ex.sliders["road.frequency"].value = 4.2
    ex.extra.value = "vehicle.mb = 1250  # +6 %\n\n"
    cfg = ex.config()
    assert cfg.road.frequency == 4.2 and cfg.vehicle.mb == 1250.0 and cfg.control.kind == "passive"
    for bad, what in (("vehicle.mb = -5", "vehicle.mb"), ("nope.key = 1", "nope.key"), ("just words", "line 1")):
        ex.extra.value = bad
        with pytest.raises(ConfigError, match=what):
            ex.config()


def test_static_explorer_page(tmp_path):
    """The page embeds every detail (each frequency's regime, time series and section) and no reference to
    anything outside it (no src/href to a URL)."""
    import re

    from ridechaos.report.explorer import explorer_data, write_explorer

    f = np.array([3.8, 4.13])
    data = explorer_data(rc.default_config(), f, periods=60)
    data["sweep"] = {"key": "road.frequency", "quantity": "x_b [m]", "f": f.tolist(), "samples": [[0.01], [0.02, 0.03]]}
    data["map"] = None
    write_explorer(tmp_path / "explorer.html", data)
    text = (tmp_path / "explorer.html").read_text()
    assert [d["regime"] for d in data["details"]] == ["periodic-1", "periodic-2"]
    for d in data["details"]:
        assert f'"f":{d["f"]}' in text and len(d["t"]) > 100 and len(d["sx"]) >= 10
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", text)
    assert '"regime":"periodic-1"' in text and "Content-Security-Policy" in text


def test_explorer_controller_inputs_and_controlled_detail():
    """Choosing a controller shows its own gains as inputs; the detail then runs its closed loop (the
    `ridechaos control` run) and says how to reproduce it."""
    pytest.importorskip("panel")
    from ridechaos.explore.app import Explorer
    from ridechaos.explore.compute import detail

    ex = Explorer(rc.default_config(), autorun=False)
    assert not ex.gains and not ex.gain_box.visible
    ex.controller.value = "pyragas"
    assert "control.pyragas_kv_pitch" in ex.gains and ex.gain_box.visible
    ex.gains["control.pyragas_kv_pitch"].value = 900.0
    ex.sliders["road.frequency"].value = 4.2
    cfg = ex.config()
    assert cfg.control.kind == "pyragas" and cfg.control.pyragas_kv_pitch == 900.0
    d = detail(cfg.replace({"control.on_periods": 20, "control.periods": 60}))
    assert d.success and d.controller == "pyragas" and d.regime == "periodic-1"  # the chaos at 4.2 Hz controlled
    assert "ridechaos control --config explore.toml --controller pyragas" in d.command()


def test_open_a_map_store(tmp_path):
    """A `ridechaos map` store opens as a regime image over its two keys."""
    from ridechaos.cli import main
    from ridechaos.explore.compute import open_overview

    assert main(["map", "--x", "road.frequency=3.8:4.3:3", "--y", "road.amplitude=0.06:0.08:2", "--periods", "20",
                 "--transient", "20", "--store", str(tmp_path / "m.zarr"), "-q"]) == 0
    ov = open_overview(tmp_path / "m.zarr")
    assert ov.image.shape == (2, 3) and ov.key == "road.frequency" and ov.key2 == "road.amplitude"
