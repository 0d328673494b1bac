"""Basins of attraction: exact symmetries and analytic basins, recurrence labels against long direct runs,
entropies, basin stability, the disturbance margin, the car's slice in its store (resumed after a kill)."""

import math
import subprocess
import sys

import numba
import numpy as np
import pytest

from ridechaos.analysis.basins import (FAILED, UNRESOLVED, FlowProblem, MapProblem, SliceAxis, basin_entropy,
                                       basin_slice, basin_stability, disturbance_margin)
from ridechaos.cli import main
from ridechaos.integrate.plugins import register_system

from .helpers import kill_once_partly_written

DELTA_TW = 0.25  # x'' + delta x' - x + x^3 = 0: the unforced twin-well Duffing oscillator


@numba.njit(inline="always")
def twin_well(t, y, system, out):
    out[0] = y[1]
    out[1] = -DELTA_TW * y[1] + y[0] - y[0] ** 3


TWIN_WELL = register_system("test_twin_well_duffing", twin_well)


def test_twin_well_duffing_basins_are_symmetric():
    """The unforced twin-well Duffing oscillator is symmetric under (x, v) -> (-x, -v): on a grid symmetric
    about 0 (which avoids the saddle's stable manifold only up to grid points on it, a set of measure zero)
    the two wells' basins mirror each other point for point, and their fractions are equal (exactly, as
    counts).  The attractors are the equilibria x = +-1 (period 1 of the stroboscopic map)."""
    pr = FlowProblem((TWIN_WELL.tag, np.zeros(1)), 2, 2 * math.pi, 100)
    ax = SliceAxis("y0", np.linspace(-2, 2, 40))
    ay = SliceAxis("y1", np.linspace(-2, 2, 40))
    sl = basin_slice(pr, ax, ay, transient=30, record=16)
    assert len(sl.attractors) == 2
    ends = sorted(float(a.samples[-1, 0]) for a in sl.attractors)
    assert ends == pytest.approx([-1.0, 1.0], abs=1e-9)
    assert all(a.regime == "periodic-1" for a in sl.attractors)
    L = sl.labels
    assert not np.isin(L, [FAILED, UNRESOLVED]).any()
    mirrored = L[::-1, ::-1]
    assert np.all(mirrored != L)  # every point's mirror image lies in the other well's basin
    f = sl.fractions()
    assert f["0"]["fraction"] == f["1"]["fraction"] == 0.5
    assert sl.entropy["boundary_boxes"] > 0  # the interleaved spiral basins cross the boxes


def test_a_map_with_analytic_basins():
    """x -> x + sin(2 pi x) / (4 pi): increasing (f' = 1 + cos(2 pi x) / 2 > 0), fixed points k/2, the
    half-integers stable (f' = 1/2) and the integers unstable (f' = 3/2), so the basin of m + 1/2 is exactly
    (m, m + 1).  The second state decays (y -> y / 2).  Labels: by the interval, point for point; fractions:
    the interval counts."""
    mp = MapProblem(lambda X: np.column_stack([X[:, 0] + np.sin(2 * np.pi * X[:, 0]) / (4 * np.pi),
                                               0.5 * X[:, 1]]), 2)
    x = np.linspace(-1.97, 1.97, 60)  # no grid point on an integer
    sl = basin_slice(mp, SliceAxis("y0", x), SliceAxis("y1", np.linspace(-1, 1, 7)), transient=60, record=16)
    assert len(sl.attractors) == 4
    where = {a.label: float(a.samples[-1, 0]) for a in sl.attractors}
    assert sorted(where.values()) == pytest.approx([-1.5, -0.5, 0.5, 1.5], abs=1e-12)
    for j, xi in enumerate(x):
        got = {where[int(v)] for v in sl.labels[:, j]}
        assert got == {math.floor(xi) + 0.5}, xi
    f = sl.fractions()
    for a in sl.attractors:
        assert f[str(a.label)]["fraction"] == pytest.approx(np.mean(np.floor(x) + 0.5 == where[a.label]), abs=1e-15)


def test_basin_entropy_of_known_grids():
    """Daza et al. 2016: a box with N_A equally likely attractors has entropy ln N_A; one attractor has 0.  A
    half/half grid whose boundary runs through the middle of boxes: S_bb = ln 2 exactly."""
    one = np.zeros((10, 10), int)
    e = basin_entropy(one, 5)
    assert e["basin_entropy"] == 0 and e["boundary_boxes"] == 0
    checker = (np.add.outer(np.arange(10), np.arange(10)) % 2).astype(int)  # every box 13:12 or 12:13
    e = basin_entropy(checker, 5)
    p = 13 / 25
    want = -(p * math.log(p) + (1 - p) * math.log(1 - p))
    assert e["basin_entropy"] == pytest.approx(want, abs=1e-12) and e["boundary_entropy"] == pytest.approx(want)
    stripes = np.zeros((10, 10), int)
    stripes[:, :5] = 1
    stripes[:, 2] = 0  # one column of the left boxes changed: each of them 20 % / 80 %
    e = basin_entropy(stripes, 5)
    q = -(0.2 * math.log(0.2) + 0.8 * math.log(0.8))
    assert e["boundary_entropy"] == pytest.approx(q) and e["basin_entropy"] == pytest.approx(q / 2)


def test_recurrence_labels_agree_with_long_direct_runs():
    """The hardening Duffing oscillator inside its hysteresis (w = 1.1, F = 0.15; tests/test_curves.py) has two
    stable period-1 orbits, small and large.  The slice's labels (200 + 16 periods) are checked against long
    direct runs (2000 periods) of 40 of its members: each ends on the orbit its label names (within 1e-6 of
    the attractor's point; both orbits converge to rounding by then)."""
    from ridechaos.analysis.orbits import flow_map

    from .test_curves import DUFFING2

    w = 1.1
    system = (DUFFING2.tag, np.array([w, 0.15]))
    pr = FlowProblem(system, 2, 2 * math.pi / w, 200)
    sl = basin_slice(pr, SliceAxis("y0", np.linspace(-4, 4, 20)), SliceAxis("y1", np.linspace(-4, 4, 20)),
                     transient=200, record=16)
    assert len(sl.attractors) == 2 and all(a.period == 1 for a in sl.attractors)
    amps = sorted(float(np.abs(a.samples[-1]).max()) for a in sl.attractors)
    assert amps[1] > 2 * amps[0]
    rng = np.random.default_rng(1)
    flat = sl.labels.ravel()
    yy, xx = np.meshgrid(sl.yaxis.values, sl.xaxis.values, indexing="ij")
    for i in rng.choice(flat.size, 40, replace=False):
        x, _, st = flow_map(system, np.array([xx.ravel()[i], yy.ravel()[i]]), t0=0.0, h=pr.period / 200,
                            n_steps=2000 * 200, monodromy=False)
        assert st.success
        att = next(a for a in sl.attractors if a.label == flat[i])
        assert np.max(np.abs(x - att.samples[-1])) < 1e-6, i


def test_basin_stability_and_margin_on_the_duffing_hysteresis():
    """Basin stability (Menck et al. 2013) from 400 random starts agrees with the grid fractions within the
    Wilson 95 % interval widened by twice the grid's own standard error; the disturbance margin of the small
    orbit along v brackets the escape: from the small orbit, a kick of the bracket's low end stays in its basin
    and one of the margin leaves it (checked by separate runs)."""
    from .test_curves import DUFFING2

    w = 1.1
    pr = FlowProblem((DUFFING2.tag, np.array([w, 0.15])), 2, 2 * math.pi / w, 200)
    sl = basin_slice(pr, SliceAxis("y0", np.linspace(-4, 4, 24)), SliceAxis("y1", np.linspace(-4, 4, 24)),
                     transient=200, record=16)
    bs = basin_stability(sl, pr, samples=400, seed=3, transient=200, record=16)
    f = sl.fractions()
    for a in sl.attractors:
        got = bs["attractors"][str(a.label)]
        lo, hi = got["ci95"]
        se = f[str(a.label)]["se"]
        assert lo - 2 * se <= f[str(a.label)]["fraction"] <= hi + 2 * se
    mg = disturbance_margin(sl, pr, direction="y1", phases=3, h_max=4.0, heights=8, refine=4, transient=200,
                            record=16)
    assert mg["margin"].shape == (3,)
    assert np.all(np.isfinite(mg["margin"]))  # a large enough kick leaves the small orbit's basin
    assert np.all(mg["margin"] - mg["bracket_low"] <= 4.0 / 8 / 2**4 + 1e-12)  # 8 heights, then 4 bisections
    # checked directly: from the small orbit at each phase, the bracket's low end stays, its high end leaves
    from ridechaos.analysis.basins import _label_new, integrate_members, orbit_states, small_orbit

    small = small_orbit(sl)
    steps = np.rint(mg["phase"] / (2 * math.pi) * pr.steps_per_period).astype(np.int64)
    base = orbit_states(pr, small.samples[-1], steps)
    for h, stays in ((mg["bracket_low"], True), (mg["margin"], False)):
        Y0 = base.copy()
        Y0[:, 1] += h
        S, codes, _, _ = integrate_members(pr, Y0, steps, 200, 16)
        lab = _label_new(sl, pr, S, codes, 0.02, 1e-5, 8, 1)
        assert np.all((lab == small.label) == stays), (h, lab)


@pytest.mark.slow  # about 60 s cold (the slice's lane runs); .ci/run's first slow batch runs it
def test_basins_command_on_the_car(tmp_path):
    """`ridechaos basins` on a small slice of the car at 3.9 Hz (inside the jump's hysteresis, 3.725-4.1 Hz,
    docs/paper-notes.md): the small period-1 orbit holds most of the slice, the large motion (non-physical:
    beyond the suspension travel) the rest; JSON, NetCDF and figure written; bad input is one line, exit 2."""
    import json

    import xarray as xr

    store, nc, png = tmp_path / "b.zarr", tmp_path / "b.nc", tmp_path / "b.png"
    args = ["basins", "--set", "road.frequency=3.9", "--x", "x_b=-0.3:0.3:12", "--y", "v_b=-3:3:12", "--transient",
            "150", "--record", "32", "--chunk", "6", "--box", "3"]
    out = subprocess.run([sys.executable, "-m", "ridechaos.cli", "-q", *args, "--store", str(store), "--out", str(nc),
                          "--plot", str(png), "--json"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    regimes = {a["regime"] for a in data["attractors"]}
    assert "periodic-1" in regimes
    small = next(a for a in data["attractors"] if a["regime"] == "periodic-1")
    assert small["members"] / 144 > 0.8 and small["max_abs"]["x_b"] < 0.03
    assert xr.load_dataset(nc)["label"].shape == (12, 12) and png.stat().st_size > 5_000
    cont = subprocess.run([sys.executable, "-m", "ridechaos.cli", "-q", "basins", "--x", "x_b=-0.2:0.2:4", "--y",
                           "v_b=-2:2:4", "--transient", "40", "--record", "16", "--box", "2", "--param",
                           "road.frequency=3.6:3.7:2", "--json"], capture_output=True, text=True, timeout=600)
    assert cont.returncode == 0, cont.stderr
    cres = json.loads(cont.stdout)
    assert cres["values"] == [3.6, 3.7] and cres["points_per_slice"] == 16
    assert all(abs(sum(t["fraction"][k] for t in cres["attractors"]) + cres["failed"][k] + cres["unresolved"][k] - 1)
               < 1e-12 for k in range(2))
    for bad, what in ((["--x", "speed=0:1:4"], "--x"), (["--base", "moon"], "--base"),
                      (["--param", "road.kind=1:2:3"], "--param"),
                      (["--record", "4"], "--record"), (["--direction", "z", "--margin"], "--direction")):
        r = subprocess.run([sys.executable, "-m", "ridechaos.cli", *args, *bad, "--store", str(tmp_path / "x.zarr")],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and what in r.stderr, (bad, r.stderr)


@pytest.mark.slow
def test_killed_basins_resume_to_the_same_store(tmp_path):
    """Kill a `ridechaos basins` subprocess once some chunks are stored, rerun it: the store equals one computed
    without interruption, and so do the attractors' fractions."""
    import json

    import xarray as xr

    args = ["basins", "--set", "road.frequency=3.9", "--x", "x_b=-0.3:0.3:24", "--y", "v_b=-3:3:24", "--transient",
            "150", "--record", "16", "--chunk", "4", "-q"]
    ref = subprocess.run([sys.executable, "-m", "ridechaos.cli", *args, "--store", str(tmp_path / "ref.zarr"),
                          "--json"], capture_output=True, text=True, timeout=900)
    assert ref.returncode == 0, ref.stderr
    store = tmp_path / "killed.zarr"
    killed = kill_once_partly_written([sys.executable, "-m", "ridechaos.cli", *args, "--store", str(store)], store,
                                      600)
    again = subprocess.run([sys.executable, "-m", "ridechaos.cli", *args, "--store", str(store), "--json"],
                           capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    a, b = xr.open_zarr(tmp_path / "ref.zarr"), xr.open_zarr(store)
    for v in ("samples", "code", "max_abs", "done"):
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v
    assert json.loads(again.stdout)["fractions"] == json.loads(ref.stdout)["fractions"]
    assert killed, "the slice finished before it could be killed: enlarge it"


@pytest.mark.slow  # about 35 s cold; .ci/run's first slow batch runs it
def test_interrupted_basins_store_resumes(tmp_path):
    """A slice stopped after one chunk (max_chunks) and resumed equals the uninterrupted slice."""
    import ridechaos as rc
    from ridechaos.studies.basins import basins_study

    cfg = rc.default_config().replace({"road.frequency": 3.9})
    ax, ay = SliceAxis("x_b", np.linspace(-0.3, 0.3, 8)), SliceAxis("v_b", np.linspace(-3, 3, 8))
    kw = dict(chunk=4, transient=60, record=16, box=4)
    full = basins_study(cfg, ax, ay, store=tmp_path / "a.zarr", **kw)
    assert basins_study(cfg, ax, ay, store=tmp_path / "b.zarr", max_chunks=1, **kw) is None
    part = basins_study(cfg, ax, ay, store=tmp_path / "b.zarr", **kw)
    assert np.array_equal(full.labels, part.labels) and full.fractions() == part.fractions()
    with pytest.raises(rc.ConfigError, match="different slice"):
        basins_study(cfg.replace({"road.frequency": 4.0}), ax, ay, store=tmp_path / "a.zarr", **kw)
    assert main(["basins", "--x", "x_b=-0.3:0.3:8", "--y", "v_b=-3:3:8", "--store", str(tmp_path / "a.zarr")]) == 2
    # a store of other code (its code_digest) is resumed only with mixed_code, which records the mix
    import zarr

    assert basins_study(cfg, ax, ay, store=tmp_path / "c.zarr", max_chunks=1, **kw) is None
    group = zarr.open_group(str(tmp_path / "c.zarr"), mode="r+")
    group.attrs["code_digest"] = "other"
    zarr.consolidate_metadata(str(tmp_path / "c.zarr"))
    with pytest.raises(rc.ConfigError, match="--store: .* was computed by other code .code_digest other against"):
        basins_study(cfg, ax, ay, store=tmp_path / "c.zarr", **kw)
    mixed = basins_study(cfg, ax, ay, store=tmp_path / "c.zarr", mixed_code=True, **kw)
    assert np.array_equal(full.labels, mixed.labels)
    assert zarr.open_group(str(tmp_path / "c.zarr"), mode="r").attrs["mixed_code"].startswith("code_digest ")


def test_global_continuation_follows_the_duffing_attractors_through_the_hysteresis():
    """Datseris et al. 2023's global continuation on the hardening Duffing oscillator (F = 0.15) across its
    hysteresis: below the lower fold (w = 1.0795 by harmonic balance, tests/test_curves.py) only the resonant
    large orbit exists, above the upper fold (1.1265) only the small one, in between both.  The matching
    carries each orbit through: exactly two tracks, the large one at w = 1.02 and 1.1, the small one at 1.1 and
    1.16, each with the whole slice where it is alone."""
    from ridechaos.analysis.basins import continue_basins

    from .test_curves import DUFFING2

    def make(w):
        return FlowProblem((DUFFING2.tag, np.array([w, 0.15])), 2, 2 * math.pi / w, 200)

    res = continue_basins(make, "w", [1.02, 1.1, 1.16], SliceAxis("y0", np.linspace(-4, 4, 12)),
                          SliceAxis("y1", np.linspace(-4, 4, 12)), transient=200, record=16)
    assert len(res["attractors"]) == 2
    large, small = sorted(res["attractors"], key=lambda t: -t["fraction"][0])
    assert large["fraction"][0] == 1.0 and small["fraction"][2] == 1.0
    assert large["fraction"][1] > 0 and small["fraction"][1] > 0
    assert large["fraction"][1] + small["fraction"][1] == pytest.approx(1.0, abs=1e-12)
    assert large["fraction"][2] == 0 and small["fraction"][0] == 0


@pytest.mark.slow
def test_basins_on_a_dask_cluster_equal_in_process(tmp_path):
    """The slice's chunks as dask.distributed tasks on a LocalCluster of worker processes (each writing its own
    region) give the store and the attractors of the in-process run."""
    pytest.importorskip("dask.distributed")
    import ridechaos as rc
    from ridechaos.studies.basins import basins_study

    cfg = rc.default_config().replace({"road.frequency": 3.9})
    ax, ay = SliceAxis("x_b", np.linspace(-0.3, 0.3, 8)), SliceAxis("v_b", np.linspace(-3, 3, 8))
    kw = dict(chunk=4, transient=60, record=16, box=4)
    a = basins_study(cfg, ax, ay, store=tmp_path / "a.zarr", **kw)
    b = basins_study(cfg, ax, ay, store=tmp_path / "b.zarr", scheduler="processes", **kw)
    assert np.array_equal(a.labels, b.labels) and a.fractions() == b.fractions()
