"""The full car's ensembles: the scalar reference kernel against single full-car runs, the lanes against the
scalar kernel (the issue 24 contract), the symmetric full car against the half car, and the packing."""

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.analysis.classify import LABELS
from ridechaos.analysis.ensemble import _pack_sine_members, ensemble, grid_updates, pack_arrays, pack_members
from ridechaos.config import ConfigError
from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.rk import integrate_fixed
from ridechaos.integrate.tableau import RK4
from ridechaos.models import fullcar as fc
from ridechaos.studies.maps import point_quantities

#: a left/right phase, so that the car rolls and the four corners differ
CFG = rc.default_config().replace({"fullcar.track_phase": 0.7})
EXACT = CFG.replace({"solver.ensemble": "exact"})
REGULAR = [i for i, name in enumerate(LABELS) if name.startswith("periodic") or name in ("quasi-periodic",
                                                                                           "unresolved")]


def test_the_full_car_members_are_packed_as_from_config_packs_them():
    """Both packing paths give FullCar.from_config's p bit for bit, the right track's shift (a fraction of each
    member's period) included."""
    ups = grid_updates({"road.frequency": [1.5, 3.0, 4.2], "road.amplitude": [0.02, 0.08]})
    assert _pack_sine_members(CFG, ups, "fullcar") is not None
    P, RP, tag, T = pack_arrays(CFG, ups, "fullcar")
    ps, roads = pack_members(CFG, ups + [{"vehicle.mb": 700.0}], "fullcar")
    for i, u in enumerate(ups + [{"vehicle.mb": 700.0}]):
        ref = fc.FullCar.from_config(CFG.replace(u))
        np.testing.assert_array_equal(ps[i], ref.p)
        np.testing.assert_array_equal(roads[i].data, ref.road.data)
        if i < len(ups):
            np.testing.assert_array_equal(P[i], ref.p)
            assert T[i] == ref.road.period
    assert len({float(p[fc.Q_SHIFT]) for p in ps[:len(ups)]}) == 3  # one shift per frequency
    with pytest.raises(ConfigError, match="--model"):
        ensemble(CFG, ups, periods=2, model="quartercar")


def test_the_full_car_ensemble_equals_single_full_car_runs():
    """The scalar reference kernel (solver.ensemble = exact) runs each member as the full car's own passive
    system (FullCar.system, corner forces 0) runs alone: the stroboscopic samples and the window statistics of
    the states and of the 24 corner outputs bit for bit."""
    ups = [{"road.frequency": 2.0}, {"road.frequency": 4.0, "stops.enabled": True}]
    periods = 12
    res = ensemble(EXACT, ups, periods=periods, model="fullcar")
    assert res.kernel == "exact" and res.model == "fullcar" and res.strobe.shape == (2, periods + 1, 14)
    assert res.names == fc.STATE_NAMES + fc.OUTPUT_NAMES and len(fc.OUTPUT_NAMES) == 24
    for i, u in enumerate(ups):
        car = fc.FullCar.from_config(EXACT.replace(u))
        T = car.road.period
        spp = EXACT.solver.steps_per_period
        n = periods * spp
        rec = Recorder(n_states=14, n_monitor=24, strobe_t0=0.0, strobe_period=T, strobe_count=periods + 1,
                       window=(0.75 * n * (T / spp), n * (T / spp)), bound=EXACT.solver.divergence_bound)
        assert integrate_fixed(car.system(), rec.state, RK4, np.zeros(14), 0.0, T / spp, n).success
        np.testing.assert_array_equal(res.strobe[i], rec.strobe()[1])
        st = rec.window_stats()
        np.testing.assert_array_equal(res.max_abs[i], st["max_abs"])
        np.testing.assert_array_equal(res.rms[i], st["rms"])
    on = res.max_abs[1, res.names.index("jounce_stop_force_fl")]
    assert on > 0 and res.max_abs[0, res.names.index("jounce_stop_force_fl")] == 0  # stops only where enabled


# 73-159 s cold (its lane and scalar exponent kernels compile); the default suite took 619 s cold in a loaded hour
@pytest.mark.slow
def test_full_car_lanes_match_the_scalar_kernel():
    """The contract of tests/test_lanes.py on the rolling full car: 1-6 Hz x 0.01-0.1 m (8 x 4), 60 periods and
    exponents over 30 more.  The same codes and regimes; on every regular member the stroboscopic samples to
    1e-12 relative per state, the window statistics to 1e-11, the exponents to 1e-4 relative (measured
    2026-12-24: at most 1e-13 on the samples)."""
    ups = grid_updates({"road.frequency": np.linspace(1.0, 6.0, 8), "road.amplitude": np.linspace(0.01, 0.1, 4)})
    a = ensemble(CFG, ups, periods=60, lle_periods=30, model="fullcar")
    b = ensemble(EXACT, ups, periods=60, lle_periods=30, model="fullcar")
    assert a.kernel.startswith("lanes=") and b.kernel == "exact"
    assert np.array_equal(a.codes, b.codes)
    qa, qb = point_quantities(CFG, a, 30), point_quantities(CFG, b, 30)
    assert np.array_equal(qa["regime"], qb["regime"])
    regular = np.isin(qb["regime"], REGULAR)
    assert regular.sum() >= 0.6 * len(ups)
    assert np.array_equal(qa["validity"][regular], qb["validity"][regular])
    scale = np.maximum(np.nanmax(np.abs(b.strobe), axis=1), 1e-300)
    err = (np.nanmax(np.abs(a.strobe - b.strobe), axis=1) / scale).max(axis=1)
    assert err[regular].max() <= 1e-12, err[regular].max()
    for q in ("max_abs", "rms"):
        x, y = getattr(a, q)[regular], getattr(b, q)[regular]
        assert np.all(np.abs(x - y) <= 1e-11 * np.abs(y) + 1e-12 * np.nanmax(np.abs(y), axis=0)), q
    np.testing.assert_allclose(a.lle[regular], b.lle[regular], rtol=1e-4, atol=1e-6)


def test_the_symmetric_full_car_ensemble_is_the_half_car():
    """Equal tracks (fullcar.track_phase 0): no roll, the left and right corners alike, and heave, pitch and
    the wheels equal the half car's ensemble to 1e-10 (the single-run reduction of tests/test_fullcar.py), in
    lanes; the map's quantities from the corners (the axle's worse corner, forces doubled) give the half car's
    regime and validity flags."""
    cfg = rc.default_config()
    ups = grid_updates({"road.frequency": [1.2, 2.5, 4.2, 5.5], "road.amplitude": [0.03, 0.08]})
    f = ensemble(cfg, ups, periods=60, model="fullcar")
    h = ensemble(cfg, ups, periods=60)
    assert f.kernel == h.kernel and f.kernel.startswith("lanes=")
    assert np.all(f.strobe[:, :, 2] == 0.0) and np.all(f.strobe[:, :, 3] == f.strobe[:, :, 4])
    idx = [0, 1, 3, 5, 7, 8, 10, 12]  # x_b, theta, x_fl, x_rl and their rates
    assert np.nanmax(np.abs(f.strobe[:, :, idx] - h.strobe)) < 1e-10
    qf, qh = point_quantities(cfg, f, 30), point_quantities(cfg, h, 30)
    for q in ("regime", "validity"):
        np.testing.assert_array_equal(qf[q], qh[q])
    for q in ("liftoff_fraction_f", "liftoff_fraction_r", "max_stop_force_f"):
        np.testing.assert_allclose(qf[q], qh[q], atol=1e-3 if "fraction" in q else 1e-6)
    assert {LABELS[i] for i in qh["regime"]} >= {"periodic-1", "non-physical"}  # both kinds of point compared


@pytest.mark.filterwarnings("ignore:Consolidated metadata")
def test_the_full_car_map(tmp_path, capsys):
    """`ridechaos map --model fullcar`: the store's values are the full car's ensemble (its roll among them), the
    store names its model and is not resumed as another model's map; the combinations the full car does not
    have are one-line errors with exit code 2."""
    import xarray as xr

    from ridechaos.cli import main

    store = tmp_path / "roll.zarr"
    x, y = "road.frequency=2:4:3", "fullcar.track_phase=0:1.5:2"
    args = ["map", "--model", "fullcar", "--x", x, "--y", y, "--quantity", "regime,max_abs_phi,max_abs_x_b",
            "--periods", "16", "--transient", "16", "--chunk", "2", "--set", "solver.steps_per_period=100"]
    assert main([*args, "--store", str(store)]) == 0
    ds = xr.open_zarr(store)
    assert ds.attrs["model"] == "fullcar"
    cfg = rc.default_config().replace({"solver.steps_per_period": 100})
    ups = [{"fullcar.track_phase": b, "road.frequency": a} for b in (0.0, 1.5) for a in (2.0, 3.0, 4.0)]
    res = ensemble(cfg, ups, periods=32, model="fullcar")
    np.testing.assert_array_equal(ds["max_abs_phi"].values.ravel(), res.max_abs[:, 2])
    np.testing.assert_array_equal(ds["max_abs_x_b"].values.ravel(), res.max_abs[:, 0])
    assert np.all(ds["max_abs_phi"].values[0] == 0.0) and np.all(ds["max_abs_phi"].values[1] > 1e-3)
    capsys.readouterr()
    half = [a for a in args if a not in ("--model", "fullcar")]
    half[half.index("regime,max_abs_phi,max_abs_x_b")] = "regime,max_abs_x_b"
    assert main([*half, "--store", str(store)]) == 2  # the half car's map in the full car's store
    assert "different map" in capsys.readouterr().err
    other = tmp_path / "o.zarr"
    for bad in (["--quantity", "max_abs_phi"], ["--model", "fullcar", "--quantity", "a_w"],
                ["--model", "fullcar", "--controller", "pyragas"], ["--model", "quartercar"]):
        assert main(["map", "--x", x, "--y", y, "--store", str(other), *bad]) == 2, bad
        err = capsys.readouterr().err.strip()
        assert err.startswith("error:") and len(err.splitlines()) == 1
    assert not other.exists()


def test_the_roll_is_a_validity_limit():
    """The full car's roll beyond validity.theta_max is flagged ``roll`` (the half car has no phi channel)."""
    from ridechaos import validity

    lim = validity.Limits.from_config(CFG)
    assert [f.name for f in validity.check(lim, {"theta": 0.1, "phi": 0.5}, {})] == ["roll"]
    assert validity.check(lim, {"theta": 0.1, "phi": 0.2}, {}) == []
    assert validity.bits_names(validity.flag_bits(["roll", "pitch"])) == ["pitch", "roll"]


def test_a_member_does_not_depend_on_its_block():
    """A member's numbers are its own, whatever its block-mates do: 16 rolling full cars on their stops (one
    lane block), one of them rolling beyond the lanes' small-angle sincos range (0.78 rad), each run alone
    gives bit for bit what it gives in the block (before 2026-12-24 such a member switched its whole block to
    the other sincos form, which rounds otherwise, and a chaotic block-mate's run changed: 0.55 rad of roll
    alone, 22.9 rad in a map's chunk)."""
    from ridechaos.integrate.vecmath import SINCOS_NEAR_ARG

    cfg = rc.default_config().replace({"stops.enabled": True})
    ups = [{"fullcar.track_phase": 0.4, "road.frequency": f} for f in np.linspace(3.0, 3.75, 16)]
    block = ensemble(cfg, ups, periods=100, model="fullcar")
    assert block.kernel.startswith("lanes=")
    assert np.nanmax(np.abs(block.strobe[:, :, 2])) > SINCOS_NEAR_ARG  # a lane takes the reduced form
    for i, u in enumerate(ups):
        alone = ensemble(cfg, [u], periods=100, model="fullcar")
        np.testing.assert_array_equal(alone.strobe[0], block.strobe[i])
        np.testing.assert_array_equal(alone.max_abs[0], block.max_abs[i])


def test_the_lane_equations_are_the_scalar_ones_at_any_state():
    """The lane form's right-hand side and outputs (models/fullcar.py) against the scalar rhs_free and
    outputs_free at 48 random states around the equilibrium: large pitch and roll (up to 1.2 rad, beyond the
    lanes' small-angle sincos), corners deep on their bump and rebound stops and tires off the road, the
    stops on and off, a left/right phase.  Every derivative and output to 1e-12 relative to its row's scale
    (they round otherwise: FMA, reciprocals, the inline sincos)."""
    import numba

    from ridechaos.integrate.lanes import lane_width

    @numba.njit
    def lanes_eval(sysl, t, y, F, k, o):
        L = y.shape[1]
        fc.forcing_lanes(L, t, sysl, F)
        fc.rhs_lanes(L, t, y, F, sysl, k)
        fc.outputs_lanes(L, t, y, F, sysl, o)

    @numba.njit
    def scalar_eval(system, t, y, k, o):
        for l in range(y.shape[1]):
            yl = y[:, l].copy()
            kl = np.empty(14)
            ol = np.empty(24)
            fc.rhs_free(t[l], yl, system, kl)
            fc.outputs_free(t[l], yl, system, ol)
            k[:, l] = kl
            o[:, l] = ol

    L = lane_width()
    rng = np.random.default_rng(7)
    for stops in (True, False):
        cfg = CFG.replace({"stops.enabled": stops, "road.frequency": 3.3})
        car = fc.FullCar.from_config(cfg)
        for _ in range(48 // L):
            y = np.empty((14, L))
            y[0] = rng.uniform(-0.25, 0.25, L)  # heave: the corners into and beyond both stops' clearances
            y[1] = rng.uniform(-1.2, 1.2, L)
            y[2] = rng.uniform(-1.2, 1.2, L)
            y[3:7] = rng.uniform(-0.15, 0.15, (4, L))  # wheels: tires compressed or off the road
            y[7:] = rng.uniform(-2.0, 2.0, (7, L))
            t = rng.uniform(0.0, 5.0, L)
            Q = np.ascontiguousarray(fc.pack_lanes(np.repeat(car.p[None], L, axis=0)).T)
            RQ = np.ascontiguousarray(np.repeat(car.road.data[None], L, axis=0).T)
            sysl = (fc.FREE.tag, Q, (car.road.rp[0], RQ))
            F, k, o = np.empty((fc.N_LANE_FORCING, L)), np.empty((14, L)), np.empty((24, L))
            lanes_eval(sysl, t, np.ascontiguousarray(y), F, k, o)
            ks, os_ = np.empty((14, L)), np.empty((24, L))
            scalar_eval((fc.FREE.tag, car.p, (car.road.rp[0], car.road.data.copy())), t, np.ascontiguousarray(y),
                        ks, os_)
            for got, ref in ((k, ks), (o, os_)):
                scale = np.max(np.abs(ref), axis=1, keepdims=True) + 1e-300
                assert np.all(np.abs(got - ref) <= 1e-12 * scale), np.max(np.abs(got - ref) / scale)
            if stops:  # the cases reached: stops pushing both ways, tires off, large angles
                assert np.any(os_[16:20] > 0) and np.any(os_[20:24] > 0) and np.any(os_[8:12] == 0)
                assert np.any(np.abs(y[2]) > 0.78)
            else:
                assert np.all(os_[16:24] == 0) and np.all(o[16:24] == 0)


def test_the_symmetric_full_car_on_its_stops_is_the_half_car_on_its_stops():
    """With the stops, equal tracks: the corners' stop forces doubled and their times on the stops
    (fullcar.axle_view) are the half car's axles' on every member whose motion is regular (the chaotic ones
    part by rounding), and the flags the same; the car works on its stops there (4.2 Hz, 0.08 m: the paper's
    point, periodic-2 on the stops, docs/paper-notes.md)."""
    cfg = rc.default_config().replace({"stops.enabled": True})
    ups = grid_updates({"road.frequency": [3.8, 4.2, 4.6], "road.amplitude": [0.06, 0.08]})
    f = ensemble(cfg, ups, periods=60, model="fullcar")
    h = ensemble(cfg, ups, periods=60)
    qf, qh = point_quantities(cfg, f, 30), point_quantities(cfg, h, 30)
    regular = np.isin(qh["regime"], REGULAR)
    assert regular.sum() >= 4
    for q in ("regime", "validity"):
        np.testing.assert_array_equal(qf[q][regular], qh[q][regular])
    for a in ("f", "r"):
        np.testing.assert_allclose(qf[f"max_stop_force_{a}"][regular], qh[f"max_stop_force_{a}"][regular],
                                   rtol=1e-6, atol=1e-3)
        np.testing.assert_allclose(qf[f"stop_fraction_{a}"][regular], qh[f"stop_fraction_{a}"][regular], atol=1e-3)
    assert np.max(qh["max_stop_force_f"][regular]) > 100.0 and np.max(qh["stop_fraction_f"][regular]) > 0.01
