"""Ride channels of every run (issue 22): accelerations of the body at the seat and the axles, dynamic tire
loads, against independent derivatives of the kept trajectory."""

import numpy as np
import pytest

import ridechaos as rc


@pytest.fixture(scope="module")
def run():
    cfg = rc.default_config().replace({"road.frequency": 2.5, "road.amplitude": 0.02, "ride.seat_position": 0.4})
    return rc.simulate(cfg, periods=40)


def test_accelerations_are_the_derivatives_of_the_kept_rates(run):
    """x_b'' and theta'' (the model's right-hand side at the kept states) against central differences of the
    kept v_b and omega: the O(h^2) difference error at h = 1 ms is below 1e-3 of the peak (measured 1.4e-4)."""
    r = run.ride_series()
    t = run.time
    for name, col in (("heave_acceleration", 4), ("pitch_acceleration", 5)):
        fd = np.gradient(run.states[:, col], t)
        err = np.max(np.abs(fd[2:-2] - r[name][2:-2]))
        assert err < 1e-3 * np.max(np.abs(r[name]))


def test_point_accelerations_follow_the_rigid_body(run):
    """A point x forward of the centre of mass moves as z = x_b - x sin(theta) (eq. (6)); its acceleration is
    the second difference of z to O(h^2) (below 1e-3 of the peak); at x = l_f and x = -l_r those are the front
    and rear axle channels, at ride.seat_position the seat."""
    r = run.ride_series()
    t = run.time
    v = run.config.vehicle
    for name, x in (("front_axle_acceleration", v.lf), ("rear_axle_acceleration", -v.lr),
                    ("seat_acceleration", 0.4)):
        z = run.states[:, 0] - x * np.sin(run.states[:, 1])
        fd = np.gradient(np.gradient(z, t), t)
        err = np.max(np.abs(fd[4:-4] - r[name][4:-4]))
        assert err < 1e-3 * np.max(np.abs(r[name])), name


def test_dynamic_tire_loads_are_zero_at_rest_and_written_with_units(run):
    rest = rc.simulate(rc.default_config().replace({"road.amplitude": 0.0}), periods=5).ride_series()
    assert np.max(np.abs(rest["dynamic_tire_load_f"])) < 1e-6  # N: the static equilibrium holds
    ds = run.to_dataset()
    for name in ("heave_acceleration", "pitch_acceleration", "seat_acceleration", "dynamic_tire_load_r"):
        assert ds[name].attrs["units"] and ds[name].shape == run.time.shape


def _linear_car(**extra):
    """The Table 1 car made linear: every cubic coefficient 0, bilateral tires (no lift-off)."""
    from ridechaos.config import SCHEMA

    upd = {k.dotted: 0.0 for k in SCHEMA if k.section == "nonlinear" and k.kind is float}
    return rc.default_config().replace(upd | {"nonlinear.tire_contact": "bilateral"} | extra)


def _heave_response(cfg, f, zf, zr, rear_tire=False):
    """Complex heave acceleration amplitude of the linear model M q'' + C q' + K q = B [z_f, z_r, z_f', z_r']
    for complex road amplitudes zf, zr at frequency f [Hz] (the half car's linear matrices); with
    ``rear_tire`` the rear dynamic tire load -(k_r1 + j w c_r1) (q_r - z_r) instead."""
    from ridechaos.models.halfcar import HalfCar

    m = HalfCar.from_config(cfg)
    M, C, K, B = m.mass_matrix(), m.linear_damping(), m.linear_stiffness(), m.road_force_vector()
    w = 2 * np.pi * np.atleast_1d(f)
    out = []
    for wi, a, b in zip(w, np.broadcast_to(zf, w.shape), np.broadcast_to(zr, w.shape)):
        F = (B[:, 0] + 1j * wi * B[:, 2]) * a + (B[:, 1] + 1j * wi * B[:, 3]) * b
        q = np.linalg.solve(K - wi**2 * M + 1j * wi * C, F)
        v = cfg.vehicle
        out.append(-(v.kr1 + 1j * wi * v.cr1) * (q[3] - b) if rear_tire else -wi**2 * q[0])
    return np.array(out)


@pytest.mark.parametrize("f", [1.5, 4.0, 8.0])
def test_a_w_on_a_sine_road_is_the_weighted_transfer_function(f):
    """Sine road, front A sin(w t), rear A sin(w t + alpha), linear car: the steady heave acceleration is the
    harmonic |H| A, so a_w = |H| A |Wk(f)| / sqrt(2) (analytic, ISO 2631-1 Annex A weighting). Agreement to
    1 % (the time-domain filter's start-up is inside the discarded transient; the residual is the linear
    model's small-angle error at A = 1 mm)."""
    from ridechaos.metrics import iso2631_wk, ride_metrics

    A = 1e-3
    cfg = _linear_car(**{"road.frequency": f, "road.amplitude": A})
    T = 1 / f
    n = int(np.ceil(20.0 / T))
    run = rc.simulate(cfg, periods=2 * n, window=(n * T, 2 * n * T))
    s = run.ride_series()
    m = ride_metrics(run.time, heave_acc=s["heave_acceleration"], window=(n * T, 2 * n * T))
    H = _heave_response(cfg, f, A, A * np.exp(1j * cfg.road.phase))[0]
    expected = abs(H) * abs(iso2631_wk(np.array([f]))[0]) / np.sqrt(2)
    assert m["a_w_heave_m_s2"] == pytest.approx(expected, rel=0.01)


@pytest.mark.slow
def test_a_w_and_dlc_on_an_iso8608_road_agree_with_the_frequency_domain():
    """ISO 8608 class C at 72 km/h, linear car, 8 realisations of 60 s: the time-domain a_w^2 and the rear
    DLC^2 lie within the 95 % band of their realisations around the frequency-domain prediction
    sum_i (amp_i^2 / 2) |H(v n_i)|^2 |W(v n_i)|^2 over the profile's harmonics (the rear wheel sees the front
    profile delayed by the wheelbase)."""
    from ridechaos.analysis.ride import ride
    from ridechaos.metrics import iso2631_wk
    from ridechaos.roads import iso8608_psd

    v = 20.0
    cfg = _linear_car(**{"road.kind": "iso8608", "road.iso_class": "C"})
    res = ride(cfg, [v], realisations=8, duration=60.0, transient=5.0)
    r = cfg.road
    edges = np.geomspace(r.n_min, r.n_max, r.n_waves + 1)
    n_i = np.sqrt(edges[:-1] * edges[1:])
    amp2 = 2.0 * iso8608_psd(n_i, r.iso_class) * np.diff(edges)  # amp_i^2
    f = v * n_i
    delay = np.exp(-2j * np.pi * f * (cfg.vehicle.lf + cfg.vehicle.lr) / v)
    H = _heave_response(cfg, f, np.ones_like(f), delay)
    aw2 = np.sum(amp2 / 2 * np.abs(H) ** 2 * np.abs(iso2631_wk(f)) ** 2)
    Nd = _heave_response(cfg, f, np.ones_like(f), delay, rear_tire=True)
    from ridechaos.models.halfcar import static_equilibrium

    dlc2 = np.sum(amp2 / 2 * np.abs(Nd) ** 2) / static_equilibrium(cfg).tire_force_r ** 2
    for key, expected in (("a_w_heave_m_s2", aw2), ("dlc_rear", dlc2)):
        vals = res.values[key][0] ** 2
        half = 2.365 * vals.std(ddof=1) / np.sqrt(vals.size)  # t_(0.975, 7)
        assert abs(vals.mean() - expected) <= max(half, 0.02 * expected), key


def test_map_ride_quantities_equal_the_single_runs(tmp_path):
    """A 2 x 2 map of a_w and dlc_r over (kf2, cf2) on an ISO 8608 road: each point equals the ride figures of
    the single run of the same configuration (one function behind both), and the figure has the carpet."""
    from ridechaos.studies.maps import parameter_map, parse_axis
    from ridechaos.plots import plot_map

    cfg = rc.default_config().replace({"road.kind": "iso8608", "road.iso_class": "C", "road.speed": 15.0,
                                       "ride.duration": 12.0, "ride.transient": 10.0})
    x = parse_axis("vehicle.kf2=15000:30000:2", "--x")
    y = parse_axis("vehicle.cf2=800:2000:2", "--y")
    ds = parameter_map(cfg, x, y, quantities=("a_w", "dlc_r"), store=tmp_path / "m.zarr", chunk=2)
    run = rc.simulate(cfg.replace({"vehicle.kf2": 30000.0, "vehicle.cf2": 800.0,
                                   "road.length": max(cfg.road.length, 15.0 * 12.0 + 10.0)}),
                      duration=12.0, output_stride=2, window=(10.0, 12.0))
    m = run.ride()
    assert ds["a_w"].values[0, 1] == pytest.approx(m["a_w_seat_m_s2"], rel=1e-12)
    assert ds["dlc_r"].values[0, 1] == pytest.approx(m["dlc_rear"], rel=1e-12)
    assert plot_map(ds, tmp_path / "m.png").stat().st_size > 1000


def test_map_ride_quantities_do_not_depend_on_the_thread_count():
    """The ride quantities' points run on threads (their kernels release the GIL): the same figures, bit for
    bit, on one thread and on two, on the ISO 8608 road and with a controller."""
    from ridechaos.studies.maps import ride_quantities

    cfg = rc.default_config().replace({"road.kind": "iso8608", "road.iso_class": "C", "road.speed": 15.0,
                                       "ride.duration": 6.0, "ride.transient": 4.0})
    ups = [{"vehicle.kf2": k} for k in (15000.0, 22000.0, 30000.0)]
    one, two = ride_quantities(cfg, ups, workers=1), ride_quantities(cfg, ups, workers=2)
    assert all(np.isfinite(one[q]).all() and np.array_equal(one[q], two[q]) for q in one)
    c = rc.default_config().replace({"road.frequency": 4.2})
    one = ride_quantities(c, ups, "pyragas", transient=10, periods=20, workers=1)
    two = ride_quantities(c, ups, "pyragas", transient=10, periods=20, workers=2)
    assert all(np.array_equal(one[q], two[q], equal_nan=True) for q in one) and np.isfinite(one["a_w"]).all()


def test_controlled_map_ride_is_the_second_half_of_the_controlled_run(tmp_path):
    """--controller with ride quantities: each point's a_w and rear DLC are those of the closed loop's body
    heave and rear tire over the second half of the controlled stretch (computed here from
    simulate_controlled's own outputs)."""
    from ridechaos.studies.maps import parameter_map, parse_axis
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.metrics import ride_metrics
    from ridechaos.models.halfcar import static_equilibrium

    cfg = rc.default_config().replace({"road.frequency": 4.2})
    x = parse_axis("vehicle.kf2=20000:30000:2", "--x")
    y = parse_axis("vehicle.cf2=1000,1500", "--y")
    ds = parameter_map(cfg, x, y, quantities=("a_w", "dlc_r"), store=tmp_path / "c.zarr", chunk=2, periods=30,
                       transient=20, controller="pyragas")
    c = cfg.replace({"vehicle.kf2": 20000.0, "vehicle.cf2": 1500.0})
    run = simulate_controlled(c, "pyragas", on_periods=20, periods=30, output_stride=1, metrics=False)
    w = (run.t_on + 0.5 * (run.t[-1] - run.t_on), run.t[-1])
    m = ride_metrics(run.t, heave_acc=run.output("body_acceleration"), tire_force_r=run.output("tire_force_r"),
                     static_tire_r=static_equilibrium(c).tire_force_r, window=w)
    assert ds["a_w"].values[1, 0] == pytest.approx(m["a_w_heave_m_s2"], rel=1e-12)
    assert ds["dlc_r"].values[1, 0] == pytest.approx(m["dlc_rear"], rel=1e-12)


def test_quarter_car_a_w_and_dlc_agree_with_the_frequency_domain():
    """A linear quarter car (m_s 300 kg, m_u 40 kg, k_s 20 kN/m, c_s 1.5 kN s/m, k_t 200 kN/m; a textbook
    passenger-car corner), integrated by scipy.signal.lsim on one ISO 8608 class C realisation at 20 m/s
    (the ridechaos profile): ride_metrics' a_w and DLC of the time series against the frequency-domain sums
    over the profile's harmonics, sum (amp_i^2 / 2) |H(v n_i)|^2 |W(v n_i)|^2. One realisation of 200 s:
    within 5 % for a_w^2 and DLC^2 (the cross terms of one finite record; measured 0.05 % and 0.2 %)."""
    from scipy import signal

    from ridechaos.metrics import iso2631_wk, ride_metrics
    from ridechaos.roads import iso8608_profile, iso8608_psd

    ms, mu, ks, cs, kt = 300.0, 40.0, 20e3, 1.5e3, 200e3
    v, T, fs = 20.0, 200.0, 500.0
    n_min, n_max, n_waves = 0.011, 2.83, 400
    t = np.arange(0.0, T, 1 / fs)
    z, _ = iso8608_profile("C", v * t, seed=11, n_min=n_min, n_max=n_max, n_waves=n_waves)
    # states (x_s, x_u, v_s, v_u); input the road z; outputs the body acceleration and the tire force k_t (z - x_u)
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-ks / ms, ks / ms, -cs / ms, cs / ms],
                  [ks / mu, -(ks + kt) / mu, cs / mu, -cs / mu]])
    B = np.array([[0], [0], [0], [kt / mu]])
    C = np.array([[-ks / ms, ks / ms, -cs / ms, cs / ms], [0, -kt, 0, 0]])
    D = np.array([[0], [kt]])
    _, y, _ = signal.lsim((A, B, C, D), z, t)
    static = (ms + mu) * 9.81
    m = ride_metrics(t, heave_acc=y[:, 0], tire_force_f=static + y[:, 1], static_tire_f=static, window=(20.0, T))
    edges = np.geomspace(n_min, n_max, n_waves + 1)
    n_i = np.sqrt(edges[:-1] * edges[1:])
    amp2 = 2.0 * iso8608_psd(n_i, "C") * np.diff(edges)
    f = v * n_i
    s = 2j * np.pi * f
    H = np.array([(C @ np.linalg.solve(si * np.eye(4) - A, B) + D)[:, 0] for si in s])
    aw2 = np.sum(amp2 / 2 * np.abs(H[:, 0]) ** 2 * np.abs(iso2631_wk(f)) ** 2)
    dlc2 = np.sum(amp2 / 2 * np.abs(H[:, 1]) ** 2) / static**2
    assert m["a_w_heave_m_s2"] ** 2 == pytest.approx(aw2, rel=0.05)
    assert m["dlc_front"] ** 2 == pytest.approx(dlc2, rel=0.05)
