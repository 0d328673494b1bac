"""Two-parameter curves of fold, period-doubling and Neimark-Sacker points and their codimension-2 points,
against exact results: the Henon map, normal-form maps, a map with a known Neimark-Sacker curve, the logistic
map, and the forced Duffing oscillator against harmonic balance."""

import math

import numba
import numpy as np
import pytest

import ridechaos as rc
from ridechaos.analysis.continuation import DiscreteMap, continue_periodic
from ridechaos.analysis.curves import continue_curve, second_compound
from ridechaos.integrate.plugins import register_system

HENON = DiscreteMap(lambda x, p: np.array([1 - p[0] * x[0] ** 2 + x[1], p[1] * x[0]]),
                    lambda x, p: np.array([[-2 * p[0] * x[0], 1.0], [p[1], 0.0]]))


def henon_fixed_point(a, b, sign=1.0):
    x = (-(1 - b) + sign * math.sqrt((1 - b) ** 2 + 4 * a)) / (2 * a)
    return np.array([x, b * x])


def kinds(curve):
    return {c.kind: c for c in curve.codim2}


def test_second_compound_has_the_products_of_eigenvalue_pairs():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(5, 5))
    mu = np.linalg.eigvals(M)
    want = np.sort_complex(np.array([mu[i] * mu[j] for i in range(5) for j in range(i + 1, 5)]))
    got = np.sort_complex(np.linalg.eigvals(second_compound(M)))
    assert np.allclose(got, want, atol=1e-10)


def test_henon_period_doubling_curve_is_analytic_with_its_1_2_resonance():
    """The Henon map's fixed point doubles on a = 3 (1 - b)^2 / 4 (exact); its second multiplier is then b
    (det M = -b), so the curve has a 1:2 resonance (a double -1) at (a, b) = (3, -1).  Tolerances: the
    corrector's 1e-10 on the residual."""
    b = 0.3
    a = 3 * (1 - b) ** 2 / 4
    c = continue_curve(HENON, henon_fixed_point(a, b) * 1.01, (a * 1.01, b), kind="pd",
                       box=((-5, 10), (-1.5, 0.95)), max_points=400)
    assert c.success and c.p.shape[0] > 50
    assert c.p[:, 1].min() < -1.2 and c.p[:, 1].max() > 0.9  # both directions, to the box
    assert np.max(np.abs(c.p[:, 0] - 3 * (1 - c.p[:, 1]) ** 2 / 4)) < 1e-9
    mu = c.multipliers
    assert np.all(np.min(np.abs(mu + 1), axis=1) < 1e-8)
    r = kinds(c)["1:2 resonance"]
    assert r.refined and np.allclose(r.p, [3.0, -1.0], atol=1e-7)
    # the cubic coefficient is c = a^2 / ((1 - b)(1 + b)) here (no zero for a > 0, b < 0.95): its test function
    # has no zero in the box, and its pole at the 1:2 resonance b = -1 is not taken for one
    assert "generalised period doubling" not in kinds(c)


def test_henon_fold_curve_is_analytic_with_its_1_1_resonance():
    """Fold of the Henon fixed point: a = -(1 - b)^2 / 4 (where the two fixed points merge); the second
    multiplier is -b, so 1:1 resonance (a double +1) at (a, b) = (-1, -1)."""
    b = 0.3
    a = -(1 - b) ** 2 / 4
    x = -(1 - b) / (2 * a)
    c = continue_curve(HENON, np.array([x, b * x]) * 1.01, (a * 1.01, b), kind="fold",
                       box=((-5, 10), (-1.5, 0.95)), max_points=400)
    assert c.success
    assert np.max(np.abs(c.p[:, 0] + (1 - c.p[:, 1]) ** 2 / 4)) < 1e-9
    r = kinds(c)["1:1 resonance"]
    assert r.refined and np.allclose(r.p, [-1.0, -1.0], atol=1e-7)


def test_cusp_of_the_normal_form_map():
    """x -> x + mu + nu x - x^3: fixed points fold on nu = 3 x^2, mu = -2 x^3 (exact), one curve through the
    cusp at (mu, nu) = (0, 0), where the quadratic coefficient -3x vanishes."""
    cm = DiscreteMap(lambda x, p: np.array([x[0] + p[0] + p[1] * x[0] - x[0] ** 3]),
                     lambda x, p: np.array([[1 + p[1] - 3 * x[0] ** 2]]))
    x = 0.5
    c = continue_curve(cm, [x * 1.02], (-2 * x**3, 3 * x**2 * 1.01), kind="fold", box=((-1, 1), (-1, 2)))
    xs = c.x[:, 0]
    assert xs.min() < -0.3 and xs.max() > 0.3  # through the cusp
    assert np.max(np.abs(c.p[:, 1] - 3 * xs**2)) < 1e-10 and np.max(np.abs(c.p[:, 0] + 2 * xs**3)) < 1e-10
    (cusp,) = c.codim2
    assert cusp.kind == "cusp" and cusp.refined and np.allclose(cusp.p, 0.0, atol=1e-9)


def test_generalised_period_doubling_of_the_normal_form_map():
    """x -> -(1 + mu) x + nu x^3 - x^5: the fixed point 0 doubles on mu = 0; the cubic coefficient is nu
    (f''' / 6), so the doubling turns from super- to subcritical at (0, 0).  The third derivative is a
    difference quotient (Richardson, O(e^4)): tolerance 1e-8."""
    gm = DiscreteMap(lambda x, p: np.array([-(1 + p[0]) * x[0] + p[1] * x[0] ** 3 - x[0] ** 5]),
                     lambda x, p: np.array([[-(1 + p[0]) + 3 * p[1] * x[0] ** 2 - 5 * x[0] ** 4]]))
    c = continue_curve(gm, [0.0], (0.01, 0.5), kind="pd", box=((-1, 1), (-1, 1)))
    assert np.max(np.abs(c.p[:, 0])) < 1e-10 and c.p[:, 1].min() < -0.9 and c.p[:, 1].max() > 0.9
    g = kinds(c)["generalised period doubling"]
    assert g.refined and abs(g.p[1]) < 1e-8 and abs(g.p[0]) < 1e-10


def test_neimark_sacker_curve_with_its_strong_resonances():
    """(x, y) -> (a x - b y + x^2, x): the fixed point 0 has det M = b, trace a, so its Neimark-Sacker curve is
    b = 1 for |a| < 2 with kappa = cos(theta) = a / 2 (exact): 1:4 at a = 0, 1:3 at a = -1, 1:2 at a = -2,
    and beyond a = -2 a neutral saddle (a real pair mu, 1/mu)."""
    nm = DiscreteMap(lambda x, p: np.array([p[0] * x[0] - p[1] * x[1] + x[0] ** 2, x[0]]),
                     lambda x, p: np.array([[p[0] + 2 * x[0], -p[1]], [1.0, 0.0]]))
    c = continue_curve(nm, [0.0, 0.0], (0.3, 1.01), kind="ns", box=((-2.6, 1.9), (0, 2)), fix=0)
    assert np.max(np.abs(c.p[:, 1] - 1)) < 1e-10
    found = kinds(c)
    for name, a in (("1:4 resonance", 0.0), ("1:3 resonance", -1.0), ("1:2 resonance", -2.0)):
        assert found[name].refined and np.allclose(found[name].p, [a, 1.0], atol=1e-8), name
    assert np.array_equal(c.neutral_saddle, c.p[:, 0] < -2.0)


def test_logistic_period_doubling_curves():
    """x -> r x (1 - x) + e: the fixed point doubles where r (1 - 2x) = -1, x = (1 + r) / 2r, e = x - r x (1 - x)
    (exact); the period-2 point doubles at r = 1 + sqrt(6) for e = 0 (exact; Strogatz, Nonlinear Dynamics and
    Chaos, sec. 10.2)."""
    lm = DiscreteMap(lambda x, p: np.array([p[0] * x[0] * (1 - x[0]) + p[1]]),
                     lambda x, p: np.array([[p[0] * (1 - 2 * x[0])]]))
    c = continue_curve(lm, [2 / 3], (3.0, 0.001), kind="pd", box=((2, 4), (-0.5, 0.5)), fix=0)
    r = c.p[:, 0]
    xs = (1 + r) / (2 * r)
    assert np.max(np.abs(c.p[:, 1] - (xs - r * xs * (1 - xs)))) < 1e-9 and r.min() < 2.5 and r.max() > 3.5
    r0 = 3.4
    x2 = ((r0 + 1) + math.sqrt((r0 + 1) * (r0 - 3))) / (2 * r0)  # a period-2 point of the plain map at r0
    # from (r0, e) near the period-2 doubling curve, r held at r0: the curve is found and traced, not given
    c2 = continue_curve(lm, [x2], (r0, -0.01), kind="pd", k=2, box=((2, 4), (-0.1, 0.1)), fix=0, max_points=400)
    assert c2.success and c2.p[:, 1].min() < -0.05 and c2.p[:, 1].max() > 0.05
    assert np.all(np.min(np.abs(c2.multipliers + 1), axis=1) < 1e-8)
    order = np.argsort(c2.p[:, 1])
    crossing = np.interp(0.0, c2.p[order, 1], c2.p[order, 0])
    # linear interpolation between points ~1e-3 apart on a smooth curve: tolerance 1e-5
    assert crossing == pytest.approx(1 + math.sqrt(6), abs=1e-5)


DELTA, ALPHA, BETA = 0.05, 1.0, 0.05  # x'' + delta x' + alpha x + beta x^3 = F cos(w t), p = (w, F)


@numba.njit(inline="always")
def duffing2(t, y, system, out):
    w = system[1][0]
    f = system[1][1]
    out[0] = y[1]
    out[1] = -DELTA * y[1] - ALPHA * y[0] - BETA * y[0] ** 3 + f * math.cos(w * t)


@numba.njit(inline="always")
def duffing2_jac(t, y, system, J):
    J[0, 0], J[0, 1] = 0.0, 1.0
    J[1, 0], J[1, 1] = -ALPHA - 3 * BETA * y[0] ** 2, -DELTA


DUFFING2 = register_system("test_duffing_two_parameters", duffing2, jacobian=duffing2_jac)


def duffing_build(p):
    return (DUFFING2.tag, np.array([p[0], p[1]])), 2 * math.pi / p[0]


def hb_fold_frequencies(F):
    """The first-harmonic folds in w at forcing F: the response [(alpha + 3/4 beta a^2 - w^2)^2 + (delta w)^2]
    a^2 = F^2 (Nayfeh & Mook, Nonlinear Oscillations, 1979, sec. 4.1) folds where dw/da = 0 on it; returned
    sorted (none below the cusp)."""
    a = np.linspace(0.05, 12, 400_000)
    K = ALPHA + 0.75 * BETA * a**2
    disc = (2 * K - DELTA**2) ** 2 - 4 * (K**2 - F**2 / a**2)
    ok = disc >= 0
    u = 0.5 * ((2 * K - DELTA**2) + np.sqrt(np.where(ok, disc, 0.0)))
    w = np.sqrt(u)
    w[~ok] = np.nan
    d = np.diff(w)
    i = np.where(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0] + 1
    return np.sort(w[i])


def hb_cusp():
    """The first-harmonic cusp where both folds meet: with O = w^2 - alpha, the folds in A = a^2 are the roots of
    27/16 beta^2 A^2 - 3 beta O A + O^2 + delta^2 w^2 = 0, a double root where O = sqrt(3) delta w, at
    A = 8 O / (9 beta); then F^2 = A [(3/4 beta A - O)^2 + (delta w)^2]."""
    w = (math.sqrt(3) * DELTA + math.sqrt(3 * DELTA**2 + 4 * ALPHA)) / 2
    O = w * w - ALPHA
    A = 8 * O / (9 * BETA)
    return w, math.sqrt(A * ((0.75 * BETA * A - O) ** 2 + (DELTA * w) ** 2))


def test_duffing_fold_curves_meet_at_the_harmonic_balance_cusp():
    """The hardening Duffing oscillator's two folds of the resonance curve, continued in (w, F) from the folds
    found at F = 0.15, follow harmonic balance and meet at its cusp.  First-harmonic balance is accurate to
    O(beta a^2), growing with the amplitude: measured 4e-5 to 1.1e-3 on the folds' frequencies (allowed 3e-3),
    6e-5 on the cusp's frequency (allowed 1e-3) and 2.3e-3 on its forcing (allowed 1e-2; F_c varies with the
    cube of the small detuning)."""
    F0 = 0.15

    def build1(w):
        return duffing_build((w, F0))

    br = continue_periodic(build1, np.zeros(2), 0.9, steps_per_period=200, p_min=0.9, p_max=1.4, ds=0.01,
                           ds_max=0.05)
    folds = [b for b in br.bifurcations if b.kind == "fold"]
    assert len(folds) == 2
    from ridechaos.analysis.continuation import FlowMap

    pmap = FlowMap(duffing_build, 200)
    f = folds[1]  # the upper fold (the up sweep's jump down)
    c = continue_curve(pmap, f.x, (f.p, F0), kind="fold", box=((0.9, 1.6), (0.005, 0.3)), max_points=300,
                       ds=0.02, ds_max=0.05, tol=1e-9)
    assert c.success, c.message
    cusp = kinds(c)["cusp"]
    wc, Fc = hb_cusp()
    assert cusp.refined
    assert cusp.p[0] == pytest.approx(wc, rel=1e-3) and cusp.p[1] == pytest.approx(Fc, rel=1e-2)
    # both folds, against harmonic balance at several forcings above the cusp
    for F in (0.1, 0.15, 0.2):
        want = hb_fold_frequencies(F)
        assert want.size == 2
        near = np.abs(c.p[:, 1] - F) < 0.02
        got = []
        for side in (c.p[:, 0] < 0.5 * (want[0] + want[1]), c.p[:, 0] >= 0.5 * (want[0] + want[1])):
            sel = near & side
            order = np.argsort(c.p[sel, 1])
            got.append(np.interp(F, c.p[sel, 1][order], c.p[sel, 0][order]))
        assert got[0] == pytest.approx(want[0], rel=3e-3) and got[1] == pytest.approx(want[1], rel=3e-3), F
    assert np.all(np.min(np.abs(c.multipliers - 1), axis=1) < 1e-6)


def test_car_period_doubling_curve_passes_through_the_doublings_continue_finds(cfg):
    """Consistency on the car: the period-doubling curve started at the doubling `continue` finds at A = 0.08 m
    (~4.10 Hz) meets the doublings that `continue` finds independently at A = 0.07 m and 0.09 m.  The curve is
    read between its points by linear interpolation (points ~0.003 Hz apart along it): tolerance 2e-5 Hz
    (measured 6e-7 and 1.2e-6)."""
    from ridechaos.analysis.continuation import continue_orbits
    from ridechaos.analysis.curves import curves_study

    br = continue_orbits(cfg, start=3.9, stop=4.3, ds=0.02, ds_max=0.05)
    st = curves_study(cfg, from_branch=br, kinds=("pd",), max_points=40, y_range=(0.06, 0.1),
                      x_range=(3.5, 4.6))
    (c,) = st.curves
    assert c.success and c.p[:, 1].min() < 0.065 and c.p[:, 1].max() > 0.095
    assert np.all(np.min(np.abs(c.multipliers + 1), axis=1) < 1e-6)
    order = np.argsort(c.p[:, 1])
    for A in (0.07, 0.09):
        f = np.interp(A, c.p[order, 1], c.p[order, 0])
        other = continue_orbits(cfg.replace({"road.amplitude": A}), start=3.8, stop=4.4, ds=0.02, ds_max=0.05)
        pds = [b.p for b in other.bifurcations if b.kind == "period-doubling"]
        assert min(abs(p - f) for p in pds) < 2e-5, (A, f, pds)


def run_cli(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "ridechaos.cli", *args], capture_output=True, text=True,
                          timeout=600)


@pytest.mark.slow  # ~25-40 s: three curves of the car end to end; the default suite keeps under 10 min cold
def test_curves_command_outputs_and_bad_input(tmp_path):
    """`ridechaos curves`: JSON, NetCDF and figure; --from a continue file gives the same curve; the doublings
    at ~4.10 and ~4.53 Hz lie on one curve (traced once, its lowest point ~0.046 m inside the box);
    bad input is one line with exit code 2."""
    import json

    import xarray as xr

    nc, png, branch = tmp_path / "c.nc", tmp_path / "c.png", tmp_path / "b.nc"
    common = ["--kind", "pd", "--y-range", "0.04:0.1", "--max-points", "60"]
    out = run_cli("-q", "curves", "--start", "3.9", "--stop", "4.6", *common, "--out", str(nc), "--plot", str(png),
                  "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert [s["curve"] for s in data["starts"]] == [0, 0] and len(data["curves"]) == 1
    assert data["curves"][0]["kind"] == "period-doubling" and data["success"] is True
    ds = xr.load_dataset(nc)
    assert ds.attrs["x_key"] == "road.frequency" and ds["x_param"].size == data["curves"][0]["points"]
    assert png.stat().st_size > 5_000
    store, over = tmp_path / "m.zarr", tmp_path / "over.png"
    assert run_cli("-q", "map", "--x", "road.frequency=4.0:4.6:4", "--y", "road.amplitude=0.04:0.1:3", "--periods",
                   "16", "--transient", "4", "--store", str(store), "--quantity", "regime").returncode == 0
    out3 = run_cli("-q", "curves", "--start", "3.9", "--stop", "4.6", *common, "--plot", str(over), "--over",
                   str(store))
    assert out3.returncode == 0, out3.stderr
    from matplotlib.image import imread

    def white(path):
        return float(np.mean(np.all(imread(path)[..., :3] > 0.97, axis=-1)))

    assert white(over) < white(png) - 0.3  # the regime map fills the axes under the curve
    assert run_cli("-q", "continue", "--start", "3.9", "--stop", "4.3", "--out", str(branch)).returncode == 0
    out2 = run_cli("-q", "curves", "--from", str(branch), *common, "--json")
    assert out2.returncode == 0, out2.stderr
    d2 = json.loads(out2.stdout)
    assert d2["starts"][0]["road.frequency"] == pytest.approx(data["starts"][0]["road.frequency"], abs=1e-9)
    for args, what in ((["--x", "road.kind"], "--x"), (["--y-range", "2:1"], "--y-range"),
                       (["--from", str(tmp_path / "none.nc")], "--from"), (["--kind", "hopf"], "--kind"),
                       (["--from", str(branch), "--x", "road.amplitude", "--y", "road.frequency"], "--from"),
                       (["--over", str(tmp_path / "none.zarr"), "--plot", str(png)], "--over"),
                       (["--over", str(store)], "--over"),
                       (["--x", "road.phase", "--over", str(store), "--plot", str(png)], "--over")):
        bad = run_cli("curves", *args)
        assert bad.returncode == 2, (args, bad.stderr)
        assert bad.stderr.strip().count("\n") == 0 and what in bad.stderr, bad.stderr


def test_difference_monodromy_equals_the_variational_one():
    """A system without a Jacobian (the full car) gets its monodromy by central differences of the period map;
    on the half car, which has both, the two agree to 1e-8 of max |M| at 4.2 Hz (central differences with
    eps = 1e-5: truncation ~1e-10, rounding ~1e-11)."""
    from ridechaos.analysis.orbits import difference_monodromy, flow_map, has_variational
    from ridechaos.models.fullcar import FullCar
    from ridechaos.models.halfcar import HalfCar

    cfg = rc.default_config().replace({"road.frequency": 4.2})
    m = HalfCar.from_config(cfg)
    assert has_variational(m.system) and not has_variational(FullCar.from_config(cfg).system())
    h = m.road.period / cfg.solver.steps_per_period
    x = np.array([0.01, 0.002, 0.003, -0.002, 0.1, 0.02, -0.05, 0.04])
    xa, Ma, _ = flow_map(m.system, x, t0=0.0, h=h, n_steps=cfg.solver.steps_per_period, monodromy=True)
    xb, Mb, _ = difference_monodromy(m.system, x, t0=0.0, h=h, n_steps=cfg.solver.steps_per_period)
    assert np.array_equal(xa, xb)
    assert np.max(np.abs(Ma - Mb)) < 1e-8 * np.max(np.abs(Ma))


def test_fullcar_continue_gives_the_half_cars_doublings(capsys):
    """`continue --model fullcar` with equal tracks (track_phase 0): the roll stays 0 and heave, pitch and each
    side obey the half car (tests/test_fullcar.py), so the period-1 branch doubles where the half car's does, to
    1e-8 Hz (measured 4e-11 with the difference monodromy)."""
    import json

    from ridechaos.analysis.continuation import continue_orbits
    from ridechaos.cli import main

    half = continue_orbits(rc.default_config(), start=4.0, stop=4.6)
    assert main(["continue", "--model", "fullcar", "--start", "4.0", "--stop", "4.6", "--json", "-q"]) == 0
    full = json.loads(capsys.readouterr().out)
    got = [b["frequency_hz"] for b in full["bifurcations"] if b["kind"] == "period-doubling"]
    want = [b.p for b in half.bifurcations if b.kind == "period-doubling"]
    assert len(want) == 2 and np.allclose(got, want, atol=1e-8, rtol=0)
    assert main(["continue", "--model", "nope"]) == 2
    assert main(["continue", "--model", "fullcar", "--with-sweep", "--plot", "x.png"]) == 2
    assert main(["curves", "--model", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "--model" in err[0] and "--with-sweep" in err[1] and "--model" in err[2]


@pytest.mark.slow
def test_fullcar_doubling_curve_in_the_track_phase():
    """The full car's period-doubling curve in (frequency, left/right track phase): an arch over the half car's
    two doublings (4.101 and 4.530 Hz at phase 0) whose top is near 1.8 rad (a phase beyond it shares the road
    between heave and roll enough that the period-1 orbit no longer doubles).  At a point of it, continuing
    the full car in frequency alone at that phase finds the doubling there, to 1e-6 Hz."""
    from ridechaos.analysis.continuation import continue_orbits
    from ridechaos.analysis.curves import curves_study

    cfg = rc.default_config()
    res = curves_study(cfg, x="road.frequency", y="fullcar.track_phase", start=4.0, stop=4.6, kinds=("pd",),
                       x_range=(3.9, 4.7), y_range=(0.0, 3.1416), max_points=40, model="fullcar")
    assert res.curves and all(c.success for c in res.curves)
    c = res.curves[0]
    assert c.x.shape[1] == 14
    assert c.p[:, 1].max() > 0.5
    j = int(np.argmin(np.abs(c.p[:, 1] - 0.5)))
    f, phase = c.p[j]
    br = continue_orbits(cfg.replace({"fullcar.track_phase": float(phase)}), start=f - 0.05, stop=f + 0.05,
                         model="fullcar")
    pd = [b.p for b in br.bifurcations if b.kind == "period-doubling"]
    assert pd and min(abs(p - f) for p in pd) < 1e-6, (f, pd)
