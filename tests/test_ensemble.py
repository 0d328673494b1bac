"""Batched ensembles: one compiled parallel call gives exactly the serial runs' numbers (the scalar reference
kernel, ``solver.ensemble = "exact"``; the SIMD lanes are tested against it in tests/test_lanes.py)."""

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.analysis.ensemble import ensemble, grid_updates
from ridechaos.config import ConfigError
from ridechaos.simulation import simulate

EXACT = rc.default_config().replace({"solver.ensemble": "exact", "solver.trajectory": "exact"})


def test_grid_updates_is_the_cartesian_product():
    u = grid_updates({"road.frequency": [1.0, 2.0], "road.amplitude": [0.01, 0.02, 0.03]})
    assert len(u) == 6 and u[0] == {"road.frequency": 1.0, "road.amplitude": 0.01}
    assert u[5] == {"road.frequency": 2.0, "road.amplitude": 0.03}


def test_ensemble_members_equal_serial_simulations():
    """Each member's stroboscopic samples and window max |x_b| equal simulate()'s for its configuration bit for
    bit (the same kernel), including a chaotic member (4.2 Hz) and the lift-off of the large amplitudes."""
    cfg = EXACT
    ups = grid_updates({"road.frequency": [1.5, 2.5, 4.2, 6.0], "road.amplitude": [0.02, 0.08]})
    r = ensemble(cfg, ups, periods=40)
    assert np.all(r.success) and r.strobe.shape == (8, 41, 8)
    for i, u in enumerate(ups):
        s = simulate(cfg.replace(u), periods=40, keep_trajectory=False)
        assert np.array_equal(s.strobe_states, r.strobe[i])
        assert s.max_abs["x_b"] == r.max_abs[i, 0] and s.rms["theta"] == r.rms[i, 1]


def test_ensemble_bad_input():
    cfg = rc.default_config()
    with pytest.raises(rc.ConfigError, match="road.kind"):
        ensemble(cfg.replace({"road.kind": "bump"}), [{}])
    with pytest.raises(rc.ConfigError, match="periods"):
        ensemble(cfg, [{}], periods=0)


@pytest.mark.parametrize("key,value", [("solver.divergence_bound", 0.01), ("solver.steps_per_period", 200),
                                       ("solver.method", "dopri5"), ("solver.ensemble", "exact")])
def test_a_members_own_solver_key_is_refused_not_ignored(key, value):
    """An ensemble runs one solver for all its members (the configuration's), so a member's own solver key would
    be silently ignored: ensembles, controlled ensembles (members and plants) and maps refuse it, naming it."""
    from ridechaos.control.ensemble import controlled_ensemble
    from ridechaos.studies.maps import MapAxis, check_request

    cfg = rc.default_config()
    with pytest.raises(rc.ConfigError, match=key):
        ensemble(cfg, [{}, {key: value}])
    with pytest.raises(rc.ConfigError, match=key):
        controlled_ensemble(cfg, "pyragas", [{}, {key: value}])
    with pytest.raises(rc.ConfigError, match=f"{key}: the plants"):
        controlled_ensemble(cfg, "pyragas", [{}, {}], plants=[{}, {key: value}])
    axis = MapAxis(key, np.array([value, value]) if not isinstance(value, str) else np.array([1.0, 2.0]))
    with pytest.raises(rc.ConfigError, match=key):
        check_request(("regime",), None, 100, x=axis, y=MapAxis("road.amplitude", np.array([0.01, 0.02])))


@pytest.mark.parametrize("kernel", ["exact", pytest.param("lanes", marks=pytest.mark.slow)])  # lanes: test_lanes
def test_ensemble_is_independent_of_the_thread_count(kernel):
    import numba

    cfg = rc.default_config().replace({"solver.ensemble": kernel})
    ups = grid_updates({"road.frequency": np.linspace(3.5, 4.6, 6)})
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = ensemble(cfg, ups, periods=30)
        numba.set_num_threads(max(2, old))
        b = ensemble(cfg, ups, periods=30)
    finally:
        numba.set_num_threads(old)
    assert np.array_equal(a.strobe, b.strobe) and np.array_equal(a.max_abs, b.max_abs)


def test_ensemble_largest_exponent_equals_the_serial_two_trajectory_method():
    """lle_periods: each member continued with its twin (1e-8, rescaled every period) gives exactly
    lyapunov_two_trajectory's estimate for its configuration (same direction, same kernel)."""
    from ridechaos.analysis.lyapunov import lyapunov_two_trajectory
    from ridechaos.models.halfcar import HalfCar

    cfg = EXACT
    ups = [{"road.frequency": 1.5}, {"road.frequency": 4.2}]
    r = ensemble(cfg, ups, periods=100, lle_periods=100)
    for i, u in enumerate(ups):
        m = HalfCar.from_config(cfg.replace(u))
        h = m.road.period / cfg.solver.steps_per_period
        ref = lyapunov_two_trajectory(m.system, np.zeros(8), h=h, n_steps=100 * 400, renorm_steps=400,
                                      transient_steps=100 * 400, bound=cfg.solver.divergence_bound)
        assert r.lle[i] == pytest.approx(ref.exponents[0], rel=1e-12, abs=1e-15)
    assert r.lle[1] > 0  # 4.2 Hz: chaotic


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pyragas", "fuzzy-sliding-delayed"])
def test_controlled_ensemble_members_equal_simulate_controlled(controller):
    """Each member of a batched closed-loop ensemble has exactly the stroboscopic samples of
    simulate_controlled for its configuration (the same kernel and history), and the same convergence verdict:
    on the scalar kernel (solver.ensemble = "exact"; Pyragas's lanes are held to it by tests/test_lanes.py)."""
    from ridechaos.control.ensemble import controlled_ensemble
    from ridechaos.control.closedloop import simulate_controlled

    cfg = EXACT
    ups = [{"road.frequency": 4.2}, {"road.frequency": 3.0, "road.amplitude": 0.05},
           {"road.frequency": 4.2, "road.amplitude": 0.06}]
    res = controlled_ensemble(cfg, controller, ups, on_periods=20, periods=40)
    assert res.success.all()
    for i, u in enumerate(ups):
        run = simulate_controlled(cfg.replace(u), controller, on_periods=20, periods=40)
        assert np.array_equal(run.strobe_y[:, :8], res.strobe[i])
        assert bool(res.converged[i]) == run.metrics["strobe_converged"]


@pytest.mark.slow  # 29 s cold (OGY's design and its scalar loop compiled); the default suite stays under 10 min
def test_ogy_runs_in_the_controlled_ensemble_as_in_simulate_controlled():
    """OGY sets its held forces once per period from the stroboscopic state: the ensemble runs its controlled
    stretch period by period (a kernel call each, the decisions in between), so a member has exactly the
    stroboscopic samples and the per-period decisions of simulate_controlled, including a member whose plant
    differs (+8 % mass) and one whose force bound keeps the control waiting (ogy_force_max)."""
    from ridechaos.control.ensemble import controlled_ensemble
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.control.robustness import mass_perturbed

    cfg = EXACT.replace({"road.frequency": 4.2})
    ups = [{}, {}, {"control.ogy_force_max": 50.0}]
    plants = [{}, {"vehicle.mb": cfg.vehicle.mb * 1.08, "vehicle.J": cfg.vehicle.J * 1.08}, {}]
    res = controlled_ensemble(cfg, "ogy", ups, on_periods=10, periods=30, plants=plants)
    assert res.kernel == "exact" and res.active.shape == (3, 30)
    for i, (u, q) in enumerate(zip(ups, plants)):
        plant = mass_perturbed(cfg) if q else None
        run = simulate_controlled(cfg.replace(u), "ogy", on_periods=10, periods=30, plant=plant)
        assert np.array_equal(run.strobe_y[:, :8], res.strobe[i]), i
        assert (res.active[i] >= 0).all() and res.active[i].mean() == run.metrics["ogy_active_fraction"]
        assert bool(res.converged[i]) == run.metrics["strobe_converged"]
    assert res.active[0].any() and not np.array_equal(res.strobe[0], res.strobe[1])
    assert res.active[2].mean() < res.active[0].mean()  # a smaller force bound waits longer


@pytest.mark.slow  # OGY's lane kernel compiles cold (about a minute)
@pytest.mark.parametrize("base,ups,on,periods,kinds", [
    # the paper's stretches: a member waits 3 periods and is captured, one at 2 Hz switches between waiting and
    # active before its capture, one waits throughout (its force bound too small): two converge, one does not
    ({}, [{}, {"road.frequency": 2.0}, {"control.ogy_force_max": 50.0}], 100, 200, "mixed"),
    # a divergence bound of 3 (m, m/s): a member fails before the switch-on (0.2 m road), one while it waits
    ({"solver.divergence_bound": 3.0}, [{}, {"road.amplitude": 0.2}, {"control.ogy_force_max": 50.0}], 10, 100,
     "failures"),
])
def test_ogy_in_lanes_makes_the_scalar_paths_decisions(base, ups, on, periods, kinds):
    """OGY in SIMD lanes (its lane law reads the held forces from its cp rows; a lane-kernel call per period, the
    decisions between): every member gets the scalar path's per-period decisions, status code, verdict and
    failed samples.  The lanes round otherwise (FMA, the inline sincos), so samples agree as far as the motion
    lets rounding grow: the first member of each case (captured; regular) within 1e-11 of each state's largest
    |.| (measured 3e-12 after 100 chaotic uncontrolled periods, 2e-14 after 10), its window statistics within
    1e-10 relative, and 1e-9 N absolute for the held forces, which tend to 0 (1e-5 N) once captured.  The 2 Hz
    member's long uncontrolled transient parts by 1e-5 before its switch-on, and its decisions still agree.
    The cases hold both decisions in one member, captures and a member never captured, and failures before and
    during the controlled stretch (checked below, so that the comparisons are not empty)."""
    from ridechaos.control.common import CL_OUTPUT_NAMES
    from ridechaos.control.ensemble import controlled_ensemble

    cfg = EXACT.replace({"road.frequency": 4.2, **base})
    ex = controlled_ensemble(cfg, "ogy", ups, on_periods=on, periods=periods)
    ln = controlled_ensemble(cfg.replace({"solver.ensemble": "lanes"}), "ogy", ups, on_periods=on, periods=periods)
    assert ex.kernel == "exact" and ln.kernel.startswith("lanes=")
    assert np.array_equal(ln.active, ex.active) and np.array_equal(ln.codes, ex.codes)
    assert np.array_equal(ln.converged, ex.converged)
    assert np.array_equal(np.isnan(ln.strobe), np.isnan(ex.strobe))
    scale = np.max(np.abs(ex.strobe[0]), axis=0)
    assert np.max(np.abs(ln.strobe[0] - ex.strobe[0]) / scale) < 1e-11
    force = np.isin(ex.names, [f"u_{s}" for s in "fr"] + [f"u_cmd_{s}" for s in "fr"])
    assert force.sum() == 4 and len(ex.names) == 8 + len(CL_OUTPUT_NAMES)
    for a, b in ((ln.rms[0], ex.rms[0]), (ln.max_abs[0], ex.max_abs[0])):
        assert np.allclose(a[~force], b[~force], rtol=1e-10, atol=0, equal_nan=True)
        assert np.allclose(a[force], b[force], rtol=0, atol=1e-9)
    if kinds == "mixed":  # both decisions within one member, captured and not
        assert ((ex.active[1] == 0).any() and (ex.active[1] == 1).any() and (ex.active[2] == 0).all())
        assert ex.converged[0] and ex.converged[1] and not ex.converged[2]
    else:  # the uncontrolled failure runs no period; the waiting member fails while controlled
        assert ex.codes[0] == 0 and ex.codes[1] != 0 and ex.codes[2] != 0
        assert (ex.active[1] == -1).all() and (ex.active[2, 0] == 0) and (ex.active[2] == -1).any()


@pytest.mark.parametrize("extra,freqs", [({}, [2.0, 4.2, 5.5]),
                                         ({"control.tau": 0.2, "control.force_limit": 800.0}, [4.0, 4.2, 4.5]),
                                         ({"control.history": "constant", "control.actuator_bandwidth": 5.0},
                                          [2.0, 4.2, 5.5])])
def test_road_members_are_the_loops_closed_loop_builds(extra, freqs):
    """The controlled ensemble's array packing (members changing only the sine road's keys, a controller declared
    road_free) gives every member the arrays closed_loop(config.replace(u)) builds, value for value: parameters,
    controller parameters (so each road_free declaration is checked: its design does not move with the road),
    scratch, nominal parameters, road rows, step, period, delay and an empty history of the same layout; other
    members and controllers take the per-member path."""
    from ridechaos.control import plugin
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.control.ensemble import _road_members

    cfg = rc.default_config().replace(extra)
    ups = grid_updates({"road.frequency": freqs, "road.amplitude": [0.03, 0.08], "road.phase": [0.0, 0.4]})
    free = [n for n in plugin.names() if plugin.get(n).decl.road_free]
    assert {"pyragas", "fuzzy-sliding-delayed", "lqr"} <= set(free) and "sliding" not in free
    for name in free:
        fast = _road_members(cfg, name, ups)
        assert fast is not None, name
        loops, P, CP, W, NP, RP, rtag, Hstep, T, Hs = fast
        for i, u in enumerate(ups):
            ref = closed_loop(cfg.replace(u), name)
            for got, want in ((P[i], ref.system.p), (CP[i], ref.cp), (W[i], ref.system.w), (NP[i], ref.system.pn),
                              (RP[i], ref.model.road.data), (loops[i].system.cp, ref.cp)):
                np.testing.assert_array_equal(got, want, err_msg=f"{name} {u}")
            assert (Hstep[i], T[i], loops[i].tau, loops[i].h, loops[i].n) == (ref.h, ref.T, ref.tau, ref.h, ref.n)
            for a, b in zip(loops[i].H, ref.H):
                np.testing.assert_array_equal(a, b)
            assert (loops[i].history_constant is None) == (ref.history_constant is None)
        assert rtag.dtype == ref.model.road.rp[0].dtype
    one = _road_members(cfg, "pyragas", ups[:1])  # a single member (a map chunk of 1): its arrays are its own
    assert all(a.flags.writeable and a.flags.c_contiguous for a in one[1:5] + (one[5],))
    np.testing.assert_array_equal(one[2][0], closed_loop(cfg.replace(ups[0]), "pyragas").cp)
    assert _road_members(cfg, "sliding", ups) is None
    assert _road_members(cfg, "pyragas", [{"vehicle.mb": 700.0}]) is None
    if "control.tau" in extra:  # a fixed delay over periods whose rings differ in size: refused on both paths
        wide = [{"road.frequency": 2.0}, {"road.frequency": 5.5}]
        for fn in (lambda: _road_members(cfg, "pyragas", wide),
                   lambda: ensemble_of(cfg, wide)):
            with pytest.raises(ConfigError, match="differ in size"):
                fn()


def ensemble_of(cfg, ups):
    """The per-member path of the controlled ensemble (the array packing switched off)."""
    from ridechaos.control import ensemble as ens

    saved = ens._road_members
    ens._road_members = lambda *args: None
    try:
        return ens.controlled_ensemble(cfg, "pyragas", ups, on_periods=1, periods=4)
    finally:
        ens._road_members = saved


@pytest.mark.parametrize("name,exact", [("pyragas", True), ("pyragas", False),
                                        pytest.param("fuzzy-sliding-delayed", True, marks=pytest.mark.slow)])
def test_road_members_run_as_the_per_member_loops(monkeypatch, name, exact):
    """The packed members run to the same results as the per-member loops, bit for bit: on the scalar kernel
    and in lanes (Pyragas), and with a switch-on hook writing each member's parameters (the paper's controller,
    slow: it compiles its ensemble kernel)."""
    from ridechaos.control import ensemble

    ups = [{"road.frequency": 4.2}, {"road.frequency": 3.0, "road.amplitude": 0.05}]
    for cfg in [EXACT if exact else rc.default_config()]:
        a = ensemble.controlled_ensemble(cfg, name, ups, on_periods=3, periods=6)
        monkeypatch.setattr(ensemble, "_road_members", lambda *args: None)
        b = ensemble.controlled_ensemble(cfg, name, ups, on_periods=3, periods=6)
        monkeypatch.undo()
        assert a.kernel == b.kernel and np.array_equal(a.codes, b.codes)
        assert np.array_equal(a.strobe, b.strobe, equal_nan=True) and np.array_equal(a.rms, b.rms, equal_nan=True)


@pytest.mark.parametrize("exact,bad,plants", [(True, 1, False), (False, 0, True)])
def test_a_member_without_a_design_is_flagged_and_the_others_run_as_without_it(monkeypatch, exact, bad, plants):
    """``undesigned="flag"`` (a map's points): a member whose design raises DesignError (here made to, at
    3 Hz; in the middle, or first with perturbed plants) is not run: STATUS_NO_DESIGN, NaN samples and
    statistics, not converged; the other members get what they get without it, bit for bit (members are
    independent, on the scalar kernel and in lanes), their plants kept with them.  By default the error is
    raised before any run (no kernel called); with no member designed every member is flagged."""
    from ridechaos.control import closedloop, ensemble
    from ridechaos.errors import DesignError
    from ridechaos.integrate.rk import STATUS_NO_DESIGN

    cfg = EXACT if exact else rc.default_config()
    ups = [{"road.frequency": 4.2}, {"road.frequency": 2.0, "road.amplitude": 0.05}]
    ups.insert(bad, {"road.frequency": 3.0})
    pl = [{"vehicle.mb": 1180.0 * f} for f in (1.0, 1.05, 0.95)] if plants else None
    good = [i for i in range(3) if i != bad]
    monkeypatch.setattr(ensemble, "_road_members", lambda *args: None)  # the per-member loops (a sliding map's)
    ref = ensemble.controlled_ensemble(cfg, "pyragas", [ups[i] for i in good], on_periods=3, periods=6,
                                       plants=None if pl is None else [pl[i] for i in good])
    real = closedloop.closed_loop

    def closed_loop(c, controller, **kw):
        if c.road.frequency == 3.0:
            raise DesignError("road.frequency: no period-1 target orbit found (made to fail by the test)")
        return real(c, controller, **kw)

    def no_run(*args, **kw):
        raise AssertionError("a kernel ran")

    monkeypatch.setattr(closedloop, "closed_loop", closed_loop)
    with monkeypatch.context() as m:
        m.setattr(ensemble, "_run_members", no_run)
        with pytest.raises(DesignError, match="made to fail"):
            ensemble.controlled_ensemble(cfg, "pyragas", ups, on_periods=3, periods=6, plants=pl)
    res = ensemble.controlled_ensemble(cfg, "pyragas", ups, on_periods=3, periods=6, plants=pl, undesigned="flag")
    assert res.codes[bad] == STATUS_NO_DESIGN and "no design" in res.messages()[bad] and not res.converged[bad]
    assert np.isnan(res.strobe[bad]).all() and np.isnan(res.max_abs[bad]).all()
    assert np.isnan(res.nonpositive[bad]).all() and res.updates == ups and res.plants == pl
    assert res.kernel == ref.kernel and np.array_equal(res.codes[good], ref.codes) and (ref.codes == 0).all()
    for f in ("strobe", "max_abs", "rms", "nonpositive", "converged"):
        assert np.array_equal(getattr(res, f)[good], getattr(ref, f), equal_nan=True), f
    none = ensemble.controlled_ensemble(cfg, "pyragas", [ups[bad]] * 2, on_periods=3, periods=6, undesigned="flag")
    assert (none.codes == STATUS_NO_DESIGN).all() and none.strobe.shape == (2, 10, 8) and np.isnan(none.rms).all()
    assert none.kernel.startswith("none")
    with pytest.raises(ValueError, match="undesigned"):
        ensemble.controlled_ensemble(cfg, "pyragas", ups, on_periods=3, periods=6, undesigned="skip")


def test_controlled_ensemble_bad_input():
    from ridechaos.control.ensemble import controlled_ensemble

    cfg = rc.default_config()
    with pytest.raises(ConfigError, match="--controller"):
        controlled_ensemble(cfg, "nonesuch", [{}])
    with pytest.raises(ConfigError, match="empty"):
        controlled_ensemble(cfg, "pyragas", [])


def test_the_members_are_packed_as_from_config_packs_them():
    """pack_members shares the nominal car's p for road-only updates: the same values, bit for bit, as packing
    every member's configuration whole (HalfCar.from_config), and the car is packed anew when a car key
    changes."""
    from ridechaos.analysis.ensemble import pack_members
    from ridechaos.models.halfcar import HalfCar

    cfg = rc.default_config()
    ups = [{"road.frequency": 3.0, "road.amplitude": 0.05}, {"vehicle.mb": 700.0}, {"road.phase": 0.1},
           {"road.frequency": 4.2, "nonlinear.kf2_cubic": 2e5}]
    ps, roads = pack_members(cfg, ups)
    for u, p, r in zip(ups, ps, roads):
        ref = HalfCar.from_config(cfg.replace(u))
        np.testing.assert_array_equal(p, ref.p)
        np.testing.assert_array_equal(r.data, ref.road.data)
        assert r.period == ref.road.period and r.rp[0].dtype == ref.road.rp[0].dtype
    assert ps[0] is ps[2] and ps[1] is not ps[0]  # the road-only members share the nominal car
    with pytest.raises(ConfigError, match="road.amplitude"):
        pack_members(cfg, [{"road.amplitude": -1.0}])  # each member's configuration is still checked


def test_the_sine_road_members_are_packed_by_arrays_bit_for_bit():
    """pack_arrays' fast path (road frequency, amplitude and phase only) gives exactly the stacked pack_members
    output; other keys take the general path; a bad value is still refused, naming its key."""
    from ridechaos.analysis.ensemble import _pack_sine_members, pack_arrays, pack_members

    cfg = rc.default_config()
    ups = grid_updates({"road.frequency": np.linspace(1, 6, 7), "road.amplitude": [0.01, 0.08],
                        "road.phase": [0.0, np.pi / 9, 1.0]})
    assert _pack_sine_members(cfg, ups) is not None
    P, RP, tag, T = pack_arrays(cfg, ups)
    ps, roads = pack_members(cfg, ups)
    np.testing.assert_array_equal(P, np.stack(ps))
    np.testing.assert_array_equal(RP, np.stack([r.data for r in roads]))
    np.testing.assert_array_equal(T, [r.period for r in roads])
    assert tag.dtype == roads[0].rp[0].dtype
    one = _pack_sine_members(cfg, [{"road.frequency": 4.0}])  # a map chunk of one member
    assert one[0].flags.writeable and one[0].flags.c_contiguous and one[0].shape == (1, P.shape[1])
    assert _pack_sine_members(cfg, [{"vehicle.mb": 700.0}]) is None
    assert _pack_sine_members(cfg.replace({"road.kind": "wavelength"}), [{"road.amplitude": 0.05}]) is None
    with pytest.raises(ConfigError, match="road.frequency"):
        pack_arrays(cfg, [{"road.frequency": 2.0}, {"road.frequency": -1.0}])
