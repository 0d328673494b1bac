"""Periodic orbits: shooting on a linear forced oscillator (exact), the car's stable orbit, and UPOs in chaos."""

import math

import numba
import numpy as np
import pytest

import ridechaos as rc
from ridechaos.analysis.orbits import find_periodic_orbit, find_upos, floquet, flow_map, shoot
from ridechaos.integrate.plugins import register_system

W0, ZETA, W = 3.0, 0.1, 2.0  # x'' + 2 zeta w0 x' + w0^2 x = cos(W t)


@numba.njit(inline="always")
def oscillator(t, y, system, out):
    out[0] = y[1]
    out[1] = -2 * ZETA * W0 * y[1] - W0 * W0 * y[0] + math.cos(W * t)


@numba.njit(inline="always")
def oscillator_jac(t, y, system, J):
    J[0, 0], J[0, 1] = 0.0, 1.0
    J[1, 0], J[1, 1] = -W0 * W0, -2 * ZETA * W0


OSC = register_system("test_orbit_oscillator", oscillator, jacobian=oscillator_jac)


def test_linear_forced_oscillator_exact_orbit_and_multipliers():
    T = 2 * math.pi / W
    orb = shoot((OSC.tag,), np.array([5.0, -3.0]), period=T, steps_per_period=400)
    assert orb.success and orb.residual < 1e-12 and orb.iterations <= 2  # linear: Newton is exact in one step
    H = 1 / (W0**2 - W**2 + 2j * ZETA * W0 * W)  # x_p = Re(H e^{iWt}) = a cos + b sin
    a, b = H.real, -H.imag
    np.testing.assert_allclose(orb.x0, [a, b * W], rtol=0, atol=1e-9)  # RK4 at h = T/400: O(h^4) ~ 1e-11
    lam1 = -ZETA * W0 + 1j * W0 * math.sqrt(1 - ZETA**2)  # eigenvalues of the unforced oscillator
    lam = np.array([lam1, lam1.conjugate()])
    mu = np.sort_complex(orb.multipliers)
    # exact multipliers of the discrete map: RK4's stability function R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24,
    # applied 400 times with z = lambda h
    z = lam * T / 400
    discrete = (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** 400
    np.testing.assert_allclose(mu, np.sort_complex(discrete), rtol=0, atol=1e-12)
    # and the continuous ones, exp(lambda T), within RK4's truncation: 400 (lambda h)^5 / 120 ~ 2e-8
    np.testing.assert_allclose(mu, np.sort_complex(np.exp(lam * T)), rtol=0, atol=5e-8)
    assert orb.stable


def test_car_stable_orbit(cfg):
    c = cfg.replace({"road.frequency": 3.0})
    orb = find_periodic_orbit(c)
    assert orb.success and orb.residual < 1e-10 and orb.stable
    # the long run converges to it: the 200-period start is within the transient's decay of the orbit
    mu, M = floquet(c, orb.x0)
    np.testing.assert_allclose(mu, orb.multipliers, rtol=1e-10)
    # the monodromy matrix against central differences of the flow map
    T = 1 / 3.0
    col = np.empty(8)
    e = np.zeros(8)
    e[0] = 1e-6
    xp, _, _ = flow_map(rc.HalfCar.from_config(c).system, orb.x0 + e, t0=0.0, h=T / 400, n_steps=400, monodromy=False)
    xm, _, _ = flow_map(rc.HalfCar.from_config(c).system, orb.x0 - e, t0=0.0, h=T / 400, n_steps=400, monodromy=False)
    col = (xp - xm) / 2e-6
    np.testing.assert_allclose(M[:, 0], col, rtol=1e-5, atol=1e-6 * np.abs(M).max())


@pytest.fixture(scope="module")
def upos():
    return find_upos(rc.default_config().replace({"road.frequency": 4.2}), sample_periods=1000, candidates=8)


def test_upos_are_true_unstable_orbits(upos):
    """Default car at 4.2 Hz (chaotic): period-1 and period-2 UPOs, residual < 1e-10, a multiplier outside 1."""
    assert {u.k for u in upos} >= {1, 2}
    for u in upos:
        assert u.success and u.residual < 1e-10 and np.max(np.abs(u.multipliers)) > 1 and not u.stable


def test_trajectory_leaves_a_upo_at_the_rate_of_its_multiplier(upos):
    u = next(o for o in upos if o.k == 1)
    c = rc.default_config().replace({"road.frequency": 4.2})
    mu, M = floquet(c, u.x0)
    w, V = np.linalg.eig(M)
    v = np.real(V[:, np.argmax(np.abs(w))])
    v /= np.linalg.norm(v)
    mu1 = abs(mu[0])
    d0 = 1e-9
    x, _, _ = flow_map(rc.HalfCar.from_config(c).system, u.x0 + d0 * v, t0=0.0, h=1 / 4.2 / 400, n_steps=400 * 20,
                       monodromy=False)
    # after 20 periods along the unstable direction: |dx| = d0 |mu_1|^20 (linear regime, d ~ 1e-8)
    growth = np.linalg.norm(x - u.x0) / d0
    assert growth == pytest.approx(mu1**20, rel=0.05)


def test_continuation_finds_duffing_folds_at_harmonic_balance():
    """Hardening Duffing (tests/test_sweep.py): the continued branch folds where harmonic balance says,
    and the sweep's jumps lie at the folds within its grid step."""
    from ridechaos.analysis.continuation import continue_periodic
    from ridechaos.analysis.sweep import SweepPoint, detect_jumps, sweep_core

    from .test_sweep import DUFFING, harmonic_balance_folds

    def build(w):
        return (DUFFING.tag, np.array([w])), 2 * math.pi / w

    br = continue_periodic(build, np.zeros(2), 0.9, steps_per_period=200, p_min=0.9, p_max=1.4, ds=0.01, ds_max=0.05)
    folds = sorted(b.p for b in br.bifurcations if b.kind == "fold")
    assert len(folds) == 2
    w_low, w_high = harmonic_balance_folds()
    # first-harmonic balance is accurate to O(beta a^2); measured agreement 1e-3, allowed 1 %
    assert folds[0] == pytest.approx(w_low, rel=0.01) and folds[1] == pytest.approx(w_high, rel=0.01)
    assert not br.stable[np.argmin(np.abs(br.p - 0.5 * (folds[0] + folds[1])) + 10 * br.stable)]  # a saddle between
    values = np.linspace(0.9, 1.4, 51)  # step 0.01
    raw = sweep_core(lambda w: SweepPoint(build(w)[0], build(w)[1], 200, 0, math.inf), values, n_states=2,
                     transient_periods=80, record_periods=20)
    (j,) = detect_jumps(values, {"x": raw.max_abs[:, :, 0]}, (raw.period > 0).any(axis=0), tolerance=0.05)
    up_from, up_to, _ = j.jumps_up["x"]
    dn_from, dn_to, _ = j.jumps_down["x"]
    assert up_from <= folds[1] <= up_to + 1e-9 or abs(folds[1] - up_from) <= 0.01
    assert dn_to - 1e-9 <= folds[0] <= dn_from or abs(folds[0] - dn_from) <= 0.01


@pytest.mark.slow
def test_car_branch_loses_stability_by_period_doubling(cfg):
    """The default car's period-1 branch in 3-5 Hz: period doublings where the sweep's up branch stops being
    period-1 (a route to the chaos at 4.2 Hz), stable before the first."""
    from ridechaos.analysis.continuation import continue_orbits

    br = continue_orbits(cfg, start=3.0, stop=5.0, ds=0.02, ds_max=0.05, max_points=400)
    pds = [b.p for b in br.bifurcations if b.kind == "period-doubling"]
    assert br.success and len(pds) >= 1
    assert 3.9 < pds[0] < 4.2
    assert br.stable[br.p < pds[0] - 0.02].all()
    assert not br.stable[(br.p > pds[0] + 0.02) & (br.p < (pds[1] if len(pds) > 1 else 5.0) - 0.02)].any()


@pytest.mark.slow
def test_branch_switching_at_period_doubling(cfg):
    """At the car's first period doubling (~4.10 Hz) a period-2 branch emanates: true period-2 orbits."""
    from ridechaos.analysis.continuation import car_builder, continue_orbits, switch_period_doubling
    from ridechaos.analysis.orbits import flow_map

    br = continue_orbits(cfg, start=3.9, stop=4.3, ds=0.02, ds_max=0.05)
    pd = next(b for b in br.bifurcations if b.kind == "period-doubling")
    build = car_builder(cfg, "road.frequency")
    two = switch_period_doubling(build, br, pd, steps_per_period=400, p_min=3.9, p_max=4.3, max_points=40)
    assert two.success and two.k == 2 and two.p.size >= 5
    for p, x in zip(two.p[:5], two.x[:5]):
        system, T = build(p)
        once, _, _ = flow_map(system, x, t0=0.0, h=T / 400, n_steps=400, monodromy=False)
        twice, _, _ = flow_map(system, once, t0=0.0, h=T / 400, n_steps=400, monodromy=False)
        assert np.max(np.abs(twice - x)) < 1e-9  # period 2 ...
        assert np.max(np.abs(once - x)) > 1e-6  # ... and not period 1
    # born at the period doubling: the branch starts within a step of it
    assert abs(two.p[0] - pd.p) < 0.05


def test_logistic_period_doubling_cascade_at_published_values():
    """The logistic map x -> r x (1 - x): continuation with branch switching finds the first four period
    doublings at r1 = 3, r2 = 1 + sqrt(6) (exact), r3 = 3.544090, r4 = 3.564407 (Feigenbaum, J. Stat. Phys. 19
    (1978) 25; Strogatz, Nonlinear Dynamics and Chaos, Table 10.2.1), published to 6 decimals: tolerance 1e-6
    (1e-9 for the exact ones); the refined points have a multiplier -1 to 1e-8."""
    from ridechaos.analysis.continuation import DiscreteMap, continue_periodic, switch_period_doubling

    logistic = DiscreteMap(lambda x, r: r * x * (1 - x), lambda x, r: np.array([[r * (1 - 2 * x[0])]]))
    br = continue_periodic(logistic, np.array([0.6]), 2.5, p_min=2.5, p_max=3.2, ds=0.02, ds_max=0.05)
    found = []
    for k, p_max in ((1, 3.5), (2, 3.556), (4, 3.566), (8, None)):  # p_max: of the period-2k branch
        assert br.success and br.k == k
        pd = next(b for b in br.bifurcations if b.kind == "period-doubling")
        assert pd.refined
        mu = logistic.iterate(pd.x, pd.p, k, True)[1][0, 0]
        assert abs(mu + 1) < 1e-8
        found.append(pd.p)
        if k < 8:
            br = switch_period_doubling(logistic, br, pd, p_min=2.5, p_max=p_max, ds=1e-3,
                                        ds_max=2e-3 / k, max_points=4000)
    assert found[0] == pytest.approx(3.0, abs=1e-9)
    assert found[1] == pytest.approx(1 + math.sqrt(6), abs=1e-9)
    assert found[2] == pytest.approx(3.544090, abs=1e-6)
    assert found[3] == pytest.approx(3.564407, abs=1e-6)


def test_refined_fold_has_multiplier_one():
    """Hardening Duffing: the refined folds are true limit points, a multiplier +1 to 1e-7."""
    from ridechaos.analysis.continuation import FlowMap, continue_periodic

    from .test_sweep import DUFFING

    pmap = FlowMap(lambda w: ((DUFFING.tag, np.array([w])), 2 * math.pi / w), 200)
    br = continue_periodic(pmap, np.zeros(2), 0.9, p_min=0.9, p_max=1.4, ds=0.01, ds_max=0.05)
    folds = [b for b in br.bifurcations if b.kind == "fold"]
    assert len(folds) == 2 and all(b.refined for b in folds)
    for b in folds:
        mu = np.linalg.eigvals(pmap.iterate(b.x, b.p, 1, True)[1])
        assert np.min(np.abs(mu - 1)) < 1e-7


def test_upo_search_on_a_failing_run_is_a_flagged_failure(capsys):
    """A run that becomes non-finite (found by the fuzz test: vehicle.kf2 = 1e308) is a numerical failure:
    exit 1 with one line saying so, and success false in JSON, not a bad-input exit 2."""
    import json

    from ridechaos.cli import main

    argv = ["-q", "upo", "--max-period", "1", "--transient", "4", "--periods", "20", "--set",
            "solver.steps_per_period=40", "--set", "vehicle.kf2=1e308"]
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: the transient run failed")
    assert main([*argv, "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["success"] is False and out["upos"] == []


def test_continuation_and_floquet_on_a_failing_run_are_flagged_failures(cfg, capsys):
    """The same non-finite flow in `continue` (its initial run) and in floquet(): exit 1 / RunFailed, not exit 2."""
    import json

    from ridechaos.analysis.orbits import RunFailed
    from ridechaos.cli import main

    argv = ["-q", "continue", "--start", "3", "--stop", "3.2", "--set", "solver.steps_per_period=40", "--set",
            "vehicle.kf2=1e308"]
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: the initial run at road.frequency = 3 failed")
    assert main([*argv, "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["success"] is False
    bad = cfg.replace({"vehicle.kf2": 1e308, "solver.steps_per_period": 40})
    with pytest.raises(RunFailed, match="the flow from x0 failed"):
        floquet(bad, np.zeros(8))


@pytest.mark.parametrize("param,value", [("road.frequency", 3.3), ("road.amplitude", 0.05), ("vehicle.mb", 1100.0)])
def test_car_builder_equals_a_full_build(cfg, param, value):
    """continuation.car_builder rebuilds only the road for a road key: the same system as HalfCar.from_config."""
    from ridechaos.analysis.continuation import car_builder
    from ridechaos.models.halfcar import HalfCar

    system, period = car_builder(cfg, param)(value)
    full = HalfCar.from_config(cfg.replace({param: value}))
    assert period == full.road.period and system[0].dtype == full.system[0].dtype
    def leaves(x):  # the arrays of a (nested) system tuple: the road is (tag, data)
        return [y for e in x for y in leaves(e)] if isinstance(x, tuple) else [x]

    for a, b in zip(leaves(system[1:]), leaves(full.system[1:]), strict=True):
        if a.dtype.names:  # a tag: its type is the identity
            assert a.dtype == b.dtype
        else:
            assert np.array_equal(a, b, equal_nan=True)  # the road's unset sin/cos cache is NaN
