"""Parameter maps: chunks of batched ensembles in a resumable Zarr store."""

import sys

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.analysis.classify import LABELS
from ridechaos.analysis.ensemble import ensemble
from ridechaos.studies.maps import parameter_map, parse_axis
from ridechaos.cli import main

from .helpers import kill_once_partly_written

pytestmark = pytest.mark.filterwarnings("ignore:Consolidated metadata")

X = "road.frequency=3.5:4.6:4"
Y = "road.amplitude=0.05:0.08:3"


def _map(store, **kw):
    return parameter_map(rc.default_config(), parse_axis(X, "--x"), parse_axis(Y, "--y"),
                         quantities=("regime", "max_abs_x_b", "period"), store=store, chunk=2, periods=40,
                         transient=20, **kw)


def test_map_values_are_the_ensembles():
    """Every point's max |x_b| is the ensemble member's (the same kernel), the regimes are valid codes and the
    store records its axes."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        ds = _map(f"{d}/m.zarr")
        x, y = parse_axis(X, "--x").values, parse_axis(Y, "--y").values
        ups = [{"road.amplitude": float(a), "road.frequency": float(f)} for a in y for f in x]
        ref = ensemble(rc.default_config(), ups, periods=60)
        assert np.array_equal(ds["max_abs_x_b"].values.ravel(), ref.max_abs[:, 0])
        assert ds["done"].values.all()
        assert set(np.unique(ds["regime"].values)) <= set(range(len(LABELS)))
        assert ds["x"].attrs["key"] == "road.frequency" and ds["y"].attrs["units"] == "m"


def test_interrupted_map_resumes_to_the_same_store(tmp_path):
    """A run stopped after 2 of 6 chunks, then rerun on the same store, equals an uninterrupted one value for
    value; a different map refuses the store."""
    a = _map(tmp_path / "a.zarr")
    part = _map(tmp_path / "b.zarr", max_chunks=2)
    assert 0 < part["done"].values.mean() < 1
    b = _map(tmp_path / "b.zarr")
    for v in ("regime", "max_abs_x_b", "period", "done"):
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True)
    with pytest.raises(rc.ConfigError, match="--store"):
        parameter_map(rc.default_config(), parse_axis(X, "--x"), parse_axis("road.amplitude=0.05:0.08:4", "--y"),
                      quantities=("regime", "max_abs_x_b", "period"), store=tmp_path / "a.zarr", chunk=2,
                      periods=40, transient=20)


def test_a_store_of_other_code_is_resumed_only_when_told_and_the_mix_is_recorded(tmp_path, capsys):
    """A store whose chunks other code computed (another code_digest: an upgrade or a local edit; another
    ensemble_kernel: another lane count or instruction set; another numba_version) is refused on resume with a
    one-line error naming what differs, exit 2, the store untouched; --mixed-code resumes it to the values of an
    uninterrupted map and appends the resuming code to its mixed_code attribute, once; a finished store is read
    whatever code made it; a dask worker running other code refuses its chunk."""
    import zarr

    from ridechaos.studies.maps import _CODE_KEYS, _compute_chunk, code_attrs

    def set_attr(key, value):
        group = zarr.open_group(str(store), mode="r+")
        group.attrs[key] = value
        zarr.consolidate_metadata(str(store))

    store = tmp_path / "m.zarr"
    _map(store, max_chunks=2)
    args = ["map", "--x", X, "--y", Y, "--quantity", "regime,max_abs_x_b,period", "--store", str(store),
            "--chunk", "2", "--periods", "40", "--transient", "20"]
    for key in _CODE_KEYS:
        true = dict(zarr.open_group(str(store), mode="r").attrs)[key]
        set_attr(key, "other")
        before = dict(zarr.open_group(str(store), mode="r").attrs)
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--store" in err[0] and f"{key} other against" in err[0], err
        group = zarr.open_group(str(store), mode="r")
        assert 0 < group["done"][...].mean() < 1 and dict(group.attrs) == before  # nothing computed or recorded
        set_attr(key, true)
    set_attr("code_digest", "other")
    ds = _map(store, mixed_code=True)
    whole = _map(tmp_path / "whole.zarr")
    for v in ("regime", "max_abs_x_b", "period", "done"):
        assert np.array_equal(ds[v].values, whole[v].values, equal_nan=True)
    attrs = code_attrs(ds.attrs["ensemble_kernel"])
    assert ds.attrs["mixed_code"] == ", ".join(f"{k} {attrs[k]}" for k in _CODE_KEYS)
    assert "resuming chunks of other code" in capsys.readouterr().err
    assert _map(store)["done"].values.all()  # finished: read as it is, whatever code made it
    assert "mixed_code" in zarr.open_group(str(store), mode="r").attrs and "other code" not in capsys.readouterr().err
    with pytest.raises(rc.ConfigError, match="--scheduler: the worker on .* runs other code .code_digest"):
        _compute_chunk(rc.default_config().as_dict(), "road.frequency", np.array([4.0]), "road.amplitude",
                       np.array([0.08]), ("regime",), str(tmp_path / "w.zarr"), 40, 20, None, "halfcar",
                       dict(attrs, code_digest="other"), slice(0, 1), slice(0, 1))


def test_cli_map_bad_input(tmp_path, capsys):
    assert main(["map", "--x", "road.frequency=1:6", "--y", Y, "--store", str(tmp_path / "m.zarr")]) == 2
    assert main(["map", "--x", "road.nope=1:6:3", "--y", Y, "--store", str(tmp_path / "m.zarr")]) == 2
    assert main(["map", "--x", X, "--y", Y, "--quantity", "lle2", "--store", str(tmp_path / "m.zarr")]) == 2
    assert main(["map", "--x", X, "--y", Y, "--scheduler", "mpi", "--store", str(tmp_path / "m.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and "--x" in err[0] and "--x" in err[1] and "--quantity" in err[2]
    assert "--scheduler" in err[3]
    assert main(["map", "--x", X, "--y", Y, "--quantity", "control_success", "--store", str(tmp_path / "m.zarr")]) == 2
    assert main(["map", "--x", X, "--y", Y, "--quantity", "lle", "--controller", "pyragas",
                 "--store", str(tmp_path / "m.zarr")]) == 2
    assert main(["map", "--x", X, "--y", Y, "--controller", "nonesuch", "--store", str(tmp_path / "m.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "--quantity" in err[0] and "--quantity" in err[1] and "--controller" in err[2]
    assert not (tmp_path / "m.zarr").exists()


@pytest.mark.slow
def test_controlled_map_is_the_controlled_ensemble(tmp_path):
    """A --controller map holds the controlled ensemble's verdicts and forces point for point; Pyragas removes
    the chaos of the default case (4.2 Hz, 0.08 m) with a small force."""
    from ridechaos.control.ensemble import controlled_ensemble

    cfg = rc.default_config()
    ax, ay = parse_axis("road.frequency=4.0,4.2", "--x"), parse_axis("road.amplitude=0.06,0.08", "--y")
    ds = parameter_map(cfg, ax, ay, quantities=("control_success", "force_rms_f", "regime"), store=tmp_path / "c.zarr",
                       chunk=1, periods=60, transient=40, controller="pyragas")
    ups = [{"road.amplitude": a, "road.frequency": f} for a in (0.06, 0.08) for f in (4.0, 4.2)]
    ref = controlled_ensemble(cfg, "pyragas", ups, on_periods=40, periods=60)
    assert np.array_equal(ds["control_success"].values.ravel(), ref.converged.astype(np.int8))
    assert np.array_equal(ds["force_rms_f"].values.ravel(), ref.rms[:, ref.names.index("u_f")])
    assert ds.attrs["controller"] == "pyragas"
    assert ds["control_success"].values[1, 1] == 1  # the paper's chaotic case, controlled
    assert ds["force_rms_f"].values[1, 1] < 5.0  # N: Pyragas is non-invasive on the reached orbit
    assert main(["map", "--x", "road.frequency=4.0,4.2", "--y", "road.amplitude=0.06,0.08", "--quantity",
                 "control_success,force_rms_f,regime", "--store", str(tmp_path / "c.zarr"), "--chunk", "1",
                 "--periods", "60", "--transient", "40", "--controller", "sliding-delayed"]) == 2  # another map


def test_a_point_without_a_design_is_marked_no_design_and_the_map_goes_on(tmp_path, monkeypatch):
    """A controlled map's point whose controller has no design there (DesignError, here made to at 4.2 Hz: a
    sliding or OGY point without a target orbit) is stored as regime no-design, success 0, NaN force; the
    chunk it shares and the other points are computed as without it."""
    from ridechaos.control import closedloop, ensemble
    from ridechaos.errors import DesignError

    cfg = rc.default_config()
    monkeypatch.setattr(ensemble, "_road_members", lambda *args: None)  # the per-member loops (a sliding map's)
    ax, ay = parse_axis("road.frequency=4.0,4.2", "--x"), parse_axis("road.amplitude=0.08", "--y")
    qs = ("control_success", "force_rms_f", "regime", "a_w")
    ref = parameter_map(cfg, ax, ay, quantities=qs, store=tmp_path / "r.zarr", chunk=2, periods=16, transient=3,
                        controller="pyragas")
    real = closedloop.closed_loop

    def closed_loop(c, controller, **kw):
        if c.road.frequency == 4.2:
            raise DesignError("road.frequency: no period-1 target orbit found (made to fail by the test)")
        return real(c, controller, **kw)

    monkeypatch.setattr(closedloop, "closed_loop", closed_loop)
    ds = parameter_map(cfg, ax, ay, quantities=qs, store=tmp_path / "m.zarr", chunk=2, periods=16, transient=3,
                       controller="pyragas")
    assert ds["done"].values.all() and LABELS[int(ds["regime"].values[0, 1])] == "no-design"
    assert ds["control_success"].values[0, 1] == 0 and np.isnan(ds["force_rms_f"].values[0, 1])
    assert np.isnan(ds["a_w"].values[0, 1])  # its ride run is not made either (simulate_controlled's design)
    for q in qs:
        assert ds[q].values[0, 0] == ref[q].values[0, 0], q
    assert LABELS[int(ref["regime"].values[0, 1])] != "no-design" and np.isfinite(ref["force_rms_f"].values[0, 1])
    assert np.isfinite(ref["a_w"].values).all() and "no-design" in ds["force_rms_f"].attrs["nan_meaning"]


def test_a_single_run_without_a_design_is_one_line_exit_2(capsys):
    """Where a map stores no-design, ``ridechaos control`` stops with one line naming the key, exit 2 (no
    period-1 target orbit for sliding at 8.5 Hz, 0.1 m: Newton does not converge there, found by a scan of
    0.5-10 Hz x 0.01-0.3 m on 2026-12-25)."""
    assert main(["control", "--controller", "sliding", "--set", "road.frequency=8.5", "--set",
                 "road.amplitude=0.1"]) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("error")]
    assert len(err) == 1 and err[0].startswith("error: road.frequency: no period-1 target orbit")


@pytest.mark.slow  # OGY's design per point and its lane kernel (cold: about a minute)
def test_an_ogy_map_is_the_controlled_ensemble(tmp_path):
    """OGY maps like the other controllers (its held forces decided per period at each point, from the
    point's own design): the map holds the controlled ensemble's verdicts and forces point for point, OGY
    captures the paper's chaotic case (4.2 Hz, 0.08 m; 100 + 200 periods, docs/paper-notes.md), and a point
    with no period-1 target orbit (8.5 Hz, 0.1 m: Newton does not converge there, found by a scan of
    0.5-10 Hz x 0.01-0.3 m on 2026-12-25) is stored as no-design while the chunk it shares is computed."""
    from ridechaos.control.ensemble import controlled_ensemble
    from ridechaos.control.sliding import target_orbit
    from ridechaos.errors import DesignError

    cfg = rc.default_config()
    with pytest.raises(DesignError, match="no period-1 target orbit"):
        target_orbit(cfg.replace({"road.frequency": 8.5, "road.amplitude": 0.1}))
    ax, ay = parse_axis("road.frequency=4.2,8.5", "--x"), parse_axis("road.amplitude=0.08,0.1", "--y")
    ds = parameter_map(cfg, ax, ay, quantities=("control_success", "force_rms_f", "regime"),
                       store=tmp_path / "o.zarr", chunk=2, periods=200, transient=100, controller="ogy")
    ups = [{"road.amplitude": a, "road.frequency": f} for a in (0.08, 0.1) for f in (4.2, 8.5)]
    ref = controlled_ensemble(cfg, "ogy", ups, on_periods=100, periods=200, undesigned="flag")
    assert np.array_equal(ds["control_success"].values.ravel(), ref.converged.astype(np.int8))
    assert np.array_equal(ds["force_rms_f"].values.ravel(), ref.rms[:, ref.names.index("u_f")], equal_nan=True)
    assert ds.attrs["controller"] == "ogy" and ds["done"].values.all()
    assert ds["control_success"].values[0, 0] == 1 and LABELS[int(ds["regime"].values[0, 0])] == "periodic-1"
    assert LABELS[int(ds["regime"].values[1, 1])] == "no-design" and ds["control_success"].values[1, 1] == 0
    assert [LABELS[int(v)] != "no-design" for v in ds["regime"].values.ravel()] == [True, True, True, False]
    with pytest.raises(DesignError):  # the ensemble's default: the error, before any run
        controlled_ensemble(cfg, "ogy", ups, on_periods=100, periods=200)


@pytest.mark.slow
def test_killed_map_resumes_to_the_same_store(tmp_path):
    """Kill a `ridechaos map` subprocess once some chunks are stored, rerun it: the store equals one computed
    without interruption."""
    import xarray as xr

    args = ["--x", "road.frequency=3.5:4.6:16", "--y", "road.amplitude=0.05:0.08:16", "--quantity",
            "regime,max_abs_x_b", "--chunk", "2", "--periods", "300", "--transient", "100", "-q"]
    assert main(["map", *args, "--store", str(tmp_path / "ref.zarr")]) == 0
    store = tmp_path / "killed.zarr"
    killed = kill_once_partly_written([sys.executable, "-m", "ridechaos.cli", "map", *args, "--store", str(store)],
                                      store, 300)
    assert main(["map", *args, "--store", str(store)]) == 0
    ref, got = xr.open_zarr(tmp_path / "ref.zarr"), xr.open_zarr(store)
    for v in ("regime", "max_abs_x_b", "done"):
        assert np.array_equal(ref[v].values, got[v].values, equal_nan=True)
    assert killed, "the map finished before it could be killed: enlarge the grid"


def test_dask_local_cluster_equals_in_process(tmp_path):
    """The map on a dask.distributed LocalCluster of 2 worker processes (each task one chunk, written by its
    worker) equals the in-process map value for value."""
    pytest.importorskip("dask.distributed")
    a = _map(tmp_path / "local.zarr")
    b = _map(tmp_path / "dask.zarr", scheduler="processes")
    for v in ("regime", "max_abs_x_b", "period", "done"):
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True)
    with pytest.raises(rc.ConfigError, match="--scheduler"):
        _map(tmp_path / "x.zarr", scheduler="threads")


def test_map_flags_converging_points(tmp_path):
    """``converging``: 1 where the period comes from samples still converging to the orbit (a slow transient,
    classify.py), 0 once settled.  At 3.0 and 3.1 Hz (exponent about -0.2 1/s) 100 transient periods leave a
    decaying oscillation, 1100 do not (3.1 Hz is tests/test_poincare_classify.py's slow transient; 3.0 Hz was
    checked the same way: period 1 converging after 100, settled after 1100)."""
    cfg = rc.default_config().replace({"solver.steps_per_period": 200})
    x, y = parse_axis("road.frequency=3.1,3.0", "--x"), parse_axis("road.amplitude=0.08", "--y")
    short = parameter_map(cfg, x, y, quantities=("regime", "period", "converging"), store=tmp_path / "a.zarr",
                          chunk=2, periods=60, transient=100)
    long = parameter_map(cfg, x, y, quantities=("regime", "period", "converging"), store=tmp_path / "b.zarr",
                         chunk=2, periods=60, transient=1100)
    assert np.all(short["period"].values == 1) and np.all(long["period"].values == 1)
    assert np.all(short["converging"].values == 1) and np.all(long["converging"].values == 0)
    assert short["converging"].attrs["flag_values"] == [0, 1]
