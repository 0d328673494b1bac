"""Never a silent NaN: every non-finite value in a NetCDF output, a map store or a JSON summary comes with a
flag that explains it (a failed run's status, a flag variable named in ``ancillary_variables``, a
``nan_meaning`` attribute, or, in control metrics, an ``undefined`` entry).  Each command is run on short
settings, in normal and in failing cases, and its outputs are audited with :func:`ridechaos.io.unflagged_nans`.
"""

import json

import numpy as np
import pytest
import xarray as xr

from ridechaos.cli import main
from ridechaos.io import unflagged_nans

FAST = ["--set", "solver.steps_per_period=40"]
SWEEP = ["--set", "sweep.num=5", "--set", "sweep.fmin=1", "--set", "sweep.fmax=12", "--set",
         "sweep.transient_periods=4", "--set", "sweep.record_periods=8"]
CONTROL = ["--set", "control.on_periods=4", "--set", "control.periods=10"]


def _unexplained_nulls(obj, path=()):
    """Paths of the nulls of a JSON document that nothing explains: a null is explained by a dict on its path
    whose ``success`` is false (a failed run) or whose ``undefined`` names the rest of the path (or a prefix)."""
    if isinstance(obj, dict):
        if obj.get("success", True) is False:
            return []
        undefined = obj.get("undefined", {})
        bad = []
        for k, v in obj.items():
            if k == "undefined":
                continue
            for p in _unexplained_nulls(v, (str(k),)):
                if not any(".".join(p[:i]) in undefined for i in range(1, len(p) + 1)):
                    bad.append(path + p)
        return bad
    if isinstance(obj, list):
        return [q for i, v in enumerate(obj) for q in _unexplained_nulls(v, path + (str(i),))]
    return [path] if obj is None else []


def _run(argv, capsys):
    capsys.readouterr()
    code = main(["-q", *argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "without a flag" not in err, err
    return code, out


def _audit(path):
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert "unflagged_nan_variables" not in ds.attrs, ds.attrs.get("unflagged_nan_variables")
        assert unflagged_nans(ds) == []
        return {k: int((~np.isfinite(v.values)).sum()) for k, v in ds.data_vars.items() if v.dtype.kind == "f"}


def _audit_json(text):
    """Every null of a JSON summary is explained (:func:`_unexplained_nulls`)."""
    assert _unexplained_nulls(json.loads(text)) == []


@pytest.mark.parametrize("argv", [
    ["simulate", "--periods", "20", *FAST],
    ["sweep", *SWEEP, *FAST],
    ["bifurcation", *SWEEP, *FAST],
    ["lyapunov", "--periods", "30", "--transient", "5", *FAST],
    ["lyapunov", "--spectrum", "--method", "variational", "--periods", "30", "--transient", "5", *FAST],
    ["poincare", "--transient", "5", "--periods", "30", *FAST],
    ["spectrum", "--transient", "5", "--periods", "40", *FAST],
    ["classify", "--transient", "5", "--periods", "60", *FAST],
    ["continue", "--start", "2", "--stop", "2.4", *FAST],
    ["control", "--controller", "pyragas", "--no-lle", *CONTROL, *FAST],
    ["control", "--controller", "fuzzy-sliding-delayed", "--no-lle", *CONTROL, *FAST],
    ["stability", "--kv-heave", "0:4000:3", "--kv-pitch", "0:2000:2", *FAST],
    ["robustness", "--samples", "2", "--no-lle", "--no-fullcar", *CONTROL, *FAST],
], ids=lambda a: "-".join(a[:2]))
def test_outputs_have_no_unflagged_nan(argv, tmp_path, capsys):
    out = tmp_path / "o.nc"
    code, text = _run([*argv, "--out", str(out), "--json"], capsys)
    assert code in (0, 1)
    _audit(out)
    _audit_json(text)


def test_a_diverged_simulation_is_flagged(tmp_path, capsys):
    out = tmp_path / "d.nc"
    code, text = _run(["simulate", "--periods", "20", "--set", "solver.divergence_bound=1e-4", *FAST,
                       "--out", str(out), "--json"], capsys)
    assert code == 1 and json.loads(text)["success"] is False
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds.attrs["success"] == 0 and "diverged" in ds.attrs["message"]
    _audit(out)


def test_sweep_failures_are_flagged_where_they_are_nan(tmp_path, capsys):
    """A divergence bound (on every state, velocities included) that some forcing frequencies exceed: those values are NaN and flag_reason says why;
    the others are finite."""
    out = tmp_path / "s.nc"
    code, _ = _run(["sweep", *SWEEP, *FAST, "--set", "solver.divergence_bound=8", "--out", str(out)], capsys)
    assert code == 0
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        nan = ~np.isfinite(ds["max_abs_x_b"].values)
        flagged = ds["flag_reason"].values != ""
        assert nan.any() and (~nan).any()  # the case exercises both
        assert not (nan & ~flagged).any()
        assert all("diverged" in r for r in ds["flag_reason"].values[nan])
    _audit(out)


def test_unsettled_control_metrics_say_why(tmp_path, capsys):
    """Control switched on for only 3 periods: the settling time is undefined, null in JSON, and the metrics
    say why (``undefined``) and flag it (``settled`` false)."""
    out = tmp_path / "c.nc"
    code, text = _run(["control", "--controller", "pyragas", "--no-lle", "--set", "control.on_periods=4",
                       "--set", "control.periods=3", *FAST, "--out", str(out), "--json"], capsys)
    assert code == 0
    m = json.loads(text)
    assert m["settling_time_s"] is None and m["settled"] is False
    assert "control.settle_tolerance" in m["undefined"]["settling_time_s"]
    _audit_json(text)
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        stored = json.loads(ds.attrs["metrics_json"])  # strict JSON: null, not NaN
        assert stored["settling_time_s"] is None and "settling_time_s" in stored["undefined"]


def test_failed_control_run_is_flagged(tmp_path, capsys):
    out = tmp_path / "f.nc"
    code, text = _run(["control", "--controller", "pyragas", "--no-lle", *CONTROL, *FAST,
                       "--set", "control.pyragas_kv_heave=1e12", "--out", str(out), "--json"], capsys)
    assert code == 1
    m = json.loads(text)
    assert m["success"] is False and m["chaos_removed"] is False
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert int(ds.attrs["status"]) != 0
    _audit(out)


@pytest.mark.filterwarnings("ignore:Consolidated metadata")
def test_map_nan_only_where_not_computed_or_diverged(tmp_path, capsys):
    store = tmp_path / "m.zarr"
    code, _ = _run(["map", "--x", "road.frequency=1:12:4", "--y", "road.amplitude=0.02,0.08", "--periods", "16",
                    "--transient", "4", "--quantity", "regime,max_abs_x_b,lle",
                    "--set", "solver.divergence_bound=8", *FAST, "--store", str(store)], capsys)
    assert code == 0
    from ridechaos.analysis.classify import LABELS

    ds = xr.open_zarr(store)
    diverged = ds["regime"].values == LABELS.index("diverged")
    assert diverged.any() and (~diverged).any()
    for q in ("max_abs_x_b", "lle"):
        nan = ~np.isfinite(ds[q].values)
        assert not (nan & ~diverged & (ds["done"].values == 1)).any(), q
        assert "nan_meaning" in ds[q].attrs


def test_unflagged_nans_rule(tmp_path, capsys):
    """The rule on a small dataset: a NaN is explained by a set flag (broadcast over a missing dimension), by
    ``nan_meaning`` or by a failed run; anything else is reported, and write_netcdf marks the file."""
    from ridechaos.io import write_netcdf

    a = np.array([[1.0, np.nan], [2.0, 3.0]])
    ds = xr.Dataset({"a": (("i", "j"), a, {"ancillary_variables": "bad"}),
                     "bad": ("i", np.array([1, 0], dtype=np.int8)),
                     "b": (("i", "j"), a.T.copy(), {"ancillary_variables": "bad"}),  # NaN at i = 1: not flagged
                     "c": ("i", np.array([np.nan, 1.0]), {"nan_meaning": "not computed"}),
                     "d": ("i", np.array([np.inf, 1.0])),
                     "why": ("i", np.array(["", "x"])),
                     "e": ("i", np.array([1.0, np.nan]), {"ancillary_variables": "why"})})
    assert unflagged_nans(ds) == ["b", "d"]
    assert unflagged_nans(ds.assign_attrs(success=0)) == []
    assert unflagged_nans(ds.assign_attrs(status=3)) == []
    write_netcdf(ds, tmp_path / "x.nc")
    assert "b, d" in capsys.readouterr().err
    with xr.open_dataset(tmp_path / "x.nc", engine="h5netcdf") as back:
        assert back.attrs["unflagged_nan_variables"] == "b d"
