"""Road inputs: f <-> v conversion (the paper's speeds), phase of the wavelength road, ISO 8608 spectra, bump, table."""

import math

import numpy as np
import pytest
from scipy.signal import welch

import ridechaos as rc
from ridechaos.roads import (KMH, ISO8608_GD0, frequency_from_speed, iso8608_profile, iso8608_psd, make_road,
                             speed_from_frequency)

# The paper, Sec. 3: f = 1.075, 1.8234, 3.6 Hz give v = 12.92, 21.92, 43.28 km/h with lambda = 3.339 m.
PAPER_SPEEDS = [(1.075, 12.92), (1.8234, 21.92), (3.6, 43.28)]


@pytest.mark.parametrize("f_hz,v_kmh", PAPER_SPEEDS)
def test_paper_speeds(f_hz, v_kmh):
    v = speed_from_frequency(f_hz, 3.339) / KMH
    # the paper rounds to 0.01 km/h; 3.6 Hz gives 43.273, which the paper prints as 43.28 (tolerance 0.01)
    assert v == pytest.approx(v_kmh, abs=0.01)
    assert frequency_from_speed(v * KMH, 3.339) == pytest.approx(f_hz, rel=1e-14)


def test_sine_road_matches_definition(cfg):
    road = make_road(cfg)
    t = np.linspace(0, 1, 101)
    z = road.evaluate(t)
    A, w, a = cfg.road.amplitude, 2 * math.pi * cfg.road.frequency, cfg.road.phase
    np.testing.assert_allclose(z[:, 0], A * np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(z[:, 1], A * np.sin(w * t + a), atol=1e-15)
    np.testing.assert_allclose(z[:, 2], A * w * np.cos(w * t), atol=1e-14)
    np.testing.assert_allclose(z[:, 3], A * w * np.cos(w * t + a), atol=1e-14)
    assert road.period == pytest.approx(1 / cfg.road.frequency)


def test_sine_road_cache_keeps_two_times_and_their_exact_values(cfg):
    """The packed sine road caches its last two times (the full car asks for t and t - shift in turn, RK4 for
    each stage time twice): an interleaved sequence, as the full car's RK4 steps ask for it, gives bit for bit
    the values of a fresh road per time, and after two new times both are held, the newer first."""
    road = make_road(cfg)
    h, shift = 1e-3, 0.137
    seq = []
    for j in range(50):  # one RK4 step: stages at t, t + h/2 (twice), t + h; each on both tracks
        t = j * h
        for s in (t, t + h / 2, t + h / 2, t + h):
            seq += [s, s - shift]
    got = road.evaluate(np.array(seq))
    fresh = np.vstack([make_road(cfg).evaluate(s) for s in seq])
    assert np.array_equal(got, fresh)
    d = road.rp[1]
    assert (d[4], d[7]) == (seq[-1], seq[-2])
    np.testing.assert_array_equal(d[5:7], [math.sin(d[1] * seq[-1]), math.cos(d[1] * seq[-1])])
    np.testing.assert_array_equal(d[8:10], [math.sin(d[1] * seq[-2]), math.cos(d[1] * seq[-2])])
    before = d.copy()
    again = road.evaluate(np.array([seq[-2], seq[-1]]))  # both cached: the entries stay as they are
    assert np.array_equal(again, fresh[-2:]) and np.array_equal(d, before)


def test_wavelength_road_delays_rear_by_wheelbase(cfg):
    c = cfg.replace({"road.kind": "wavelength", "road.speed": 12.0, "road.wavelength": 3.339})
    road = make_road(c)
    delay = (c.vehicle.lf + c.vehicle.lr) / 12.0
    t = np.linspace(1, 2, 50)
    np.testing.assert_allclose(road.evaluate(t)[:, 1], road.evaluate(t - delay)[:, 0], atol=1e-14)
    assert road.period == pytest.approx(3.339 / 12.0)


def test_bump(cfg):
    c = cfg.replace({"road.kind": "bump", "road.bump_height": 0.1, "road.bump_length": 0.5, "road.speed": 5.0,
                     "road.bump_start": 1.0})
    road = make_road(c)
    t_mid = (1.0 + 0.25) / 5.0
    z = road.evaluate(np.array([0.0, t_mid, t_mid + (c.vehicle.lf + c.vehicle.lr) / 5.0]))
    assert z[0].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert z[1, 0] == pytest.approx(0.1, rel=1e-14)  # front wheel on the crest
    assert z[2, 1] == pytest.approx(0.1, rel=1e-14)  # rear wheel on it one wheelbase later
    assert road.period is None


def test_iso8608_band_power_follows_the_class_psd():
    """Harmonic superposition: the power in each octave equals the integral of Gd(n) = Gd(n0) (n/n0)^-2."""
    ds = 0.1
    s = np.arange(0, 8000, ds)
    z, dz = iso8608_profile("C", s, seed=3, n_min=0.011, n_max=2.83, n_waves=400)
    n, G = welch(z, fs=1 / ds, nperseg=2**14)
    gd0 = ISO8608_GD0["C"]  # 256e-6 m^3 (ISO 8608 Table 1, class C geometric mean)
    for lo in (0.04, 0.08, 0.16, 0.32, 0.64, 1.28):
        hi = 2 * lo
        sel = (n >= lo) & (n < hi)
        measured = np.trapezoid(G[sel], n[sel])
        exact = gd0 * 0.1**2 * (1 / lo - 1 / hi)  # integral of Gd(n0) n0^2 n^-2
        # the variance of a sum of sinusoids is deterministic; 15 % covers Welch leakage at the octave edges
        assert measured == pytest.approx(exact, rel=0.15), (lo, measured, exact)
    # total variance: integral of Gd over [n_min, n_max] (finite record: cross terms ~ 1/(L dn), 10 %)
    assert np.var(z) == pytest.approx(gd0 * 0.1**2 * (1 / 0.011 - 1 / 2.83), rel=0.10)
    # the slope is the derivative of the profile (central difference, eps = 1e-5 m)
    sq = s[::997]
    zp, _ = iso8608_profile("C", sq + 1e-5, seed=3, n_min=0.011, n_max=2.83, n_waves=400)
    zm, _ = iso8608_profile("C", sq - 1e-5, seed=3, n_min=0.011, n_max=2.83, n_waves=400)
    np.testing.assert_allclose((zp - zm) / 2e-5, dz[::997], rtol=1e-5, atol=1e-7)


def test_iso8608_road_uses_libm_so_a_seeded_road_is_the_same_on_every_machine():
    """numpy's vector power and log differ from libm in the last bit on AVX-512 machines (14 of 200 PSD
    values measured), which made a seeded ISO 8608 road, and every run on it, depend on the instruction set
    (the golden digests of simulate_iso8608 failed there). The PSD and the band edges are libm's, element by
    element: bit for bit math.pow and math.log10, and the edges within 1 ulp-ish of numpy.geomspace."""
    from ridechaos.roads import ISO8608_N0, ISO8608_WAVINESS, _geomspace

    n = np.geomspace(0.011, 2.83, 200)
    want = np.array([ISO8608_GD0["C"] * math.pow(x / ISO8608_N0, -ISO8608_WAVINESS) for x in n])
    assert np.array_equal(iso8608_psd(n, "C"), want)
    assert iso8608_psd(np.array([[0.1, 0.2]]), "A").shape == (1, 2)
    e = _geomspace(0.011, 2.83, 201)
    y = np.linspace(math.log10(0.011), math.log10(2.83), 201)
    assert e[0] == 0.011 and e[-1] == 2.83
    assert np.array_equal(e[1:-1], [math.pow(10.0, v) for v in y[1:-1]])
    np.testing.assert_allclose(e, np.geomspace(0.011, 2.83, 201), rtol=4.5e-16, atol=0)


def test_iso8608_classes_scale_by_four():
    assert [ISO8608_GD0[c] / 16e-6 for c in "ABCDEFGH"] == [1, 4, 16, 64, 256, 1024, 4096, 16384]
    assert iso8608_psd(np.array([0.2]), "A")[0] == pytest.approx(16e-6 / 4)


def test_iso8608_road_is_seeded_and_rear_follows_front(cfg):
    c = cfg.replace({"road.kind": "iso8608", "road.speed": 20.0, "road.length": 200.0, "road.seed": 7})
    r1, r2 = make_road(c), make_road(c)
    t = np.linspace(0.5, 5, 200)
    np.testing.assert_array_equal(r1.evaluate(t), r2.evaluate(t))
    other = make_road(c.replace({"road.seed": 8})).evaluate(t)
    assert np.max(np.abs(other - r1.evaluate(t))) > 1e-3
    delay = (c.vehicle.lf + c.vehicle.lr) / 20.0
    z = r1.evaluate(t)
    zd = r1.evaluate(t - delay)
    # the rear track is the front track one wheelbase later (Hermite interpolation error < 1e-4 m)
    np.testing.assert_allclose(z[:, 1], zd[:, 0], atol=1e-4)


def test_table_road_from_csv(tmp_path, cfg):
    t = np.linspace(0, 2, 201)
    zf = 0.01 * np.sin(2 * np.pi * t)
    path = tmp_path / "road.csv"
    np.savetxt(path, np.column_stack([t, zf]), delimiter=",", header="time_s,front_m", comments="")
    c = cfg.replace({"road.kind": "table", "road.table_file": str(path), "road.table_delay": 0.2})
    road = make_road(c)
    tq = np.linspace(0.3, 1.7, 57)
    z = road.evaluate(tq)
    np.testing.assert_allclose(z[:, 0], 0.01 * np.sin(2 * np.pi * tq), atol=1e-7)
    np.testing.assert_allclose(z[:, 2], 0.02 * np.pi * np.cos(2 * np.pi * tq), atol=1e-4)
    np.testing.assert_allclose(z[:, 1], 0.01 * np.sin(2 * np.pi * (tq - 0.2)), atol=1e-7)
    run = rc.simulate(c, duration=1.0)
    assert run.success


@pytest.mark.parametrize("content,match", [("a,b\nx,y\n", "cannot read"), ("0,1\n", "expected >= 2 rows"),
                                           ("0,0\n0,1\n", "strictly increasing"), ("0,nan\n1,0\n", "non-finite")])
def test_bad_table_is_a_config_error(tmp_path, cfg, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(rc.ConfigError, match=match):
        make_road(cfg.replace({"road.kind": "table", "road.table_file": str(path)}))
    with pytest.raises(rc.ConfigError, match="no such file"):
        make_road(cfg.replace({"road.kind": "table", "road.table_file": str(tmp_path / "missing.csv")}))


def test_uneven_table_is_resampled_exactly(tmp_path, cfg):
    path = tmp_path / "uneven.csv"
    path.write_text("0,0,0\n0.1,0.1,0.2\n0.26,0.26,0.52\n")
    road = make_road(cfg.replace({"road.kind": "table", "road.table_file": str(path)}))
    z = road.evaluate(np.array([0.0, 0.05, 0.1, 0.2, 0.26, 0.3]))
    # a natural cubic spline through collinear points is the line itself; held flat after the last time
    np.testing.assert_allclose(z[:, 0], [0.0, 0.05, 0.1, 0.2, 0.26, 0.26], atol=1e-12)
    np.testing.assert_allclose(z[:, 1], [0.0, 0.1, 0.2, 0.4, 0.52, 0.52], atol=1e-12)


def test_iso8608_uniform_grid_rotations_equal_the_direct_sum():
    """On a uniform grid the profile is summed by rotating phasors (re-anchored every 256 nodes); it equals
    the direct sum of cosines (the path of any other grid) to rounding: 1e-11 relative (measured 3e-13 for z,
    2e-12 for dz/ds over 100 000 nodes)."""
    s = np.arange(0.0, 1770.0, 0.0177)
    z, dz = iso8608_profile("C", s, seed=3, n_min=0.011, n_max=2.83, n_waves=400)
    s2 = s.copy()
    s2[1] += 1e-9  # not uniform: the direct sum
    z2, dz2 = iso8608_profile("C", s2, seed=3, n_min=0.011, n_max=2.83, n_waves=400)
    keep = np.arange(s.size) != 1
    assert np.max(np.abs(z - z2)[keep]) < 1e-11 * np.max(np.abs(z))
    assert np.max(np.abs(dz - dz2)[keep]) < 1e-11 * np.max(np.abs(dz))
