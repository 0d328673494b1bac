"""The half-car model: Table 2, static equilibrium, Jacobian, energy, linear frequency response, scipy cross-check."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ridechaos as rc
from ridechaos.models.halfcar import PASSIVE, HalfCar, _eval, static_equilibrium
from ridechaos.roads import make_road

from .conftest import fd_jacobian


def check_static(model: HalfCar) -> float:
    """Largest |acceleration| of the zero state on a flat road (should be round-off)."""
    flat = model.config.replace({"road.kind": "sine", "road.amplitude": 0.0})
    out = np.empty(8)
    _eval((PASSIVE.tag, model.p, make_road(flat).rp), 0.0, np.zeros(8), out)
    return float(np.max(np.abs(out)))

# The paper's Table 2 ("this research"), quoted to 4 decimals.
PAPER_TABLE2 = (1.0750, 1.8234, 9.4976, 9.8139)


def test_table2_natural_frequencies(cfg):
    f = rc.modes(cfg).natural_frequencies_hz
    # to 4 decimals: |f - paper| <= half a unit of the last quoted digit
    np.testing.assert_allclose(f, PAPER_TABLE2, rtol=0, atol=0.5e-4)


def test_tangent_modes_equal_linear_modes_without_damping(linear):
    undamped = linear.replace({"vehicle.cf2": 0.0, "vehicle.cr2": 0.0, "vehicle.cf1": 0.0, "vehicle.cr1": 0.0})
    m = rc.modes(undamped)
    # cubic terms zero: the tangent at the static equilibrium is the linear part itself
    np.testing.assert_allclose(m.tangent_frequencies_hz, m.natural_frequencies_hz, rtol=1e-10)
    np.testing.assert_allclose(m.tangent_damping_ratios, 0.0, atol=1e-10)


def test_cubic_stiffening_raises_tangent_frequencies(linear):
    cfg = linear
    base = rc.modes(cfg).tangent_frequencies_hz
    stiff = rc.modes(cfg.replace({"nonlinear.kf2_cubic": 3e5, "nonlinear.kr2_cubic": 3e5})).tangent_frequencies_hz
    assert np.all(stiff[:2] > base[:2])


@pytest.mark.parametrize("k3", [0.0, 3e5, 1e7])
def test_static_equilibrium_solves_the_laws(cfg, k3):
    c = cfg.replace({"nonlinear.kf2_cubic": k3, "nonlinear.kr2_cubic": k3, "nonlinear.kf1_cubic": k3,
                     "nonlinear.kr1_cubic": k3})
    s = static_equilibrium(c)
    v = c.vehicle
    for x, k, f in ((s.suspension_deflection_f, v.kf2, s.suspension_force_f),
                    (s.suspension_deflection_r, v.kr2, s.suspension_force_r)):
        assert k * x + k3 * x**3 == pytest.approx(f, rel=1e-13)
        assert x < 0  # compressed
    for z, k, n in ((s.tire_deflection_f, v.kf1, s.tire_force_f), (s.tire_deflection_r, v.kr1, s.tire_force_r)):
        assert -(k * z + k3 * z**3) == pytest.approx(n, rel=1e-13)
    # total load equals total weight
    assert s.tire_force_f + s.tire_force_r == pytest.approx((v.mb + v.mf + v.mr) * v.g, rel=1e-14)


@pytest.mark.parametrize("k3", [1e55, 1e300])
def test_very_stiff_cubic_law_converges(cfg, k3):
    s = static_equilibrium(cfg.replace({"nonlinear.kf2_cubic": k3}))
    x = s.suspension_deflection_f
    assert cfg.vehicle.kf2 * x + k3 * x * x * x == pytest.approx(s.suspension_force_f, rel=1e-9)


def test_softening_spring_that_cannot_carry_the_load_is_an_error(cfg):
    with pytest.raises(rc.ConfigError, match="kf2_cubic"):
        static_equilibrium(cfg.replace({"nonlinear.kf2_cubic": -1e6}))


@pytest.mark.parametrize("contact", ["bilateral", "unilateral"])
def test_flat_road_stays_at_rest(cfg, contact):
    c = cfg.replace({"road.amplitude": 0.0, "nonlinear.kf2_cubic": 3e5, "nonlinear.cr2_cubic": 50.0,
                     "nonlinear.tire_contact": contact})
    assert check_static(HalfCar.from_config(c)) < 1e-12
    run = rc.simulate(c, periods=20)
    assert run.success
    assert np.max(np.abs(run.states)) < 1e-12


@pytest.mark.parametrize("contact", ["bilateral", "unilateral"])
def test_jacobian_matches_finite_differences(cfg, contact):
    c = cfg.replace({"nonlinear.kf2_cubic": 3e5, "nonlinear.kr2_cubic": 2e5, "nonlinear.cf2_cubic": 40.0,
                     "nonlinear.cr2_cubic": 30.0, "nonlinear.kf1_cubic": 1e6, "nonlinear.tire_contact": contact})
    m = HalfCar.from_config(c)
    rng = np.random.default_rng(1)
    for _ in range(5):
        y = rng.normal(scale=[0.03, 0.05, 0.01, 0.01, 0.3, 0.5, 0.5, 0.5])
        t = rng.uniform(0, 1)
        J = m.jacobian_at(y, t)
        Jfd = fd_jacobian(m, y, t)
        np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-4 * np.abs(Jfd).max())


@pytest.mark.parametrize("contact", ["bilateral", "unilateral"])
def test_structured_tangent_equals_dense_jacobian_product(cfg, contact):
    """halfcar.tangent (the structured J v) against the analytic Jacobian applied densely, and its base part
    against rhs bit for bit; unilateral cases include wheels off the road (large positive wheel heave)."""
    from ridechaos.analysis.lyapunov import tangent_system
    from ridechaos.models.halfcar import _eval

    c = cfg.replace({"nonlinear.kf2_cubic": 3e5, "nonlinear.kr2_cubic": 2e5, "nonlinear.cf2_cubic": 40.0,
                     "nonlinear.cr2_cubic": 30.0, "nonlinear.kf1_cubic": 1e6, "nonlinear.tire_contact": contact})
    m = HalfCar.from_config(c)
    rng = np.random.default_rng(2)
    off_road = 0
    for trial in range(8):
        y = rng.normal(scale=[0.03, 0.05, 0.05, 0.05, 0.3, 0.5, 0.5, 0.5])
        t = rng.uniform(0, 1)
        V = rng.normal(size=(3, 8))
        z = np.concatenate([y, V.ravel()])
        out = np.empty_like(z)
        _eval(tangent_system(m.system, 8), t, z, out)
        J = m.jacobian_at(y, t)
        off_road += int(np.any(m.evaluate_outputs(np.array([t]), y[None])[0, 4:6] <= 0.0))
        assert np.array_equal(out[:8], m.derivative(y, t))
        # the structured sums round differently from the dense ones: relative to the largest term
        scale = np.abs(J) @ np.abs(V).T
        np.testing.assert_allclose(out[8:].reshape(3, 8), (J @ V.T).T, rtol=0, atol=1e-13 * scale.max())
    if contact == "unilateral":
        assert off_road > 0  # the lift-off branch was exercised


def _energy(cfg, model, y, t_road=None):
    """Total mechanical energy (kinetic + springs about their unloaded length + gravity) [J]."""
    v, nl, s = cfg.vehicle, cfg.nonlinear, model.static
    xb, th, xf, xr, vb, om, vf, vr = y.T
    X_f = s.suspension_deflection_f + xb - xf - v.lf * np.sin(th)
    X_r = s.suspension_deflection_r + xb - xr + v.lr * np.sin(th)
    Z_f = s.tire_deflection_f + xf
    Z_r = s.tire_deflection_r + xr

    def pot(k, k3, x):
        return 0.5 * k * x**2 + 0.25 * k3 * x**4

    kin = 0.5 * (v.mb * vb**2 + v.J * om**2 + v.mf * vf**2 + v.mr * vr**2)
    springs = (pot(v.kf2, nl.kf2_cubic, X_f) + pot(v.kr2, nl.kr2_cubic, X_r) + pot(v.kf1, nl.kf1_cubic, Z_f)
               + pot(v.kr1, nl.kr1_cubic, Z_r))
    grav = v.g * (v.mb * xb + v.mf * xf + v.mr * xr)
    return kin + springs + grav


@pytest.mark.parametrize("k3", [0.0, 1e6])
def test_undamped_unforced_energy_conserved_to_rk4_accuracy(linear, k3):
    cfg = linear
    """The undamped, unforced model is conservative; RK4's energy error falls as h^4."""
    c = cfg.replace({"vehicle.cf2": 0.0, "vehicle.cr2": 0.0, "vehicle.cf1": 0.0, "vehicle.cr1": 0.0,
                     "road.amplitude": 0.0, "nonlinear.kf2_cubic": k3, "nonlinear.kr2_cubic": k3})
    m = HalfCar.from_config(c)
    y0 = np.array([0.05, 0.03, 0.01, -0.01, 0.0, 0.0, 0.0, 0.0])
    e0 = _energy(c, m, y0[None, :])[0]
    scale = e0 - _energy(c, m, np.zeros((1, 8)))[0]  # energy above the rest state
    drifts = []
    for spp in (100, 200, 400):
        run = rc.simulate(c.replace({"solver.steps_per_period": spp}), periods=50, y0=y0)
        drifts.append(np.max(np.abs(_energy(c, m, run.states) - e0)) / scale)
    assert drifts[-1] < 1e-4  # h = 1 ms: (w_hop h)^4 ~ 1e-5
    slope = np.log(drifts[0] / drifts[-1]) / np.log(4.0)
    assert 3.5 < slope < 5.5, (drifts, slope)


def _amplitude(t, x, omega):
    """Least-squares amplitude of the omega-harmonic in x(t)."""
    A = np.column_stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(A, x, rcond=None)[0]
    return math.hypot(a, b)


@pytest.mark.parametrize("f_hz", [0.5, 1.0, 1.8, 3.0, 6.0, 9.6, 12.0])
def test_linear_limit_matches_frequency_response(linear_cfg, f_hz):
    """Cubic terms zero, bilateral, A = 1 mm: steady state = (-w^2 M + i w C + K)^-1 F_road within 0.5 %."""
    c = linear_cfg.replace({"road.frequency": f_hz})
    m = HalfCar.from_config(c)
    w = 2 * math.pi * f_hz
    A, alpha = c.road.amplitude, c.road.phase
    Z = np.array([A, A * np.exp(1j * alpha)])
    road = np.array([Z[0], Z[1], 1j * w * Z[0], 1j * w * Z[1]])
    H = -w**2 * m.mass_matrix() + 1j * w * m.linear_damping() + m.linear_stiffness()
    X = np.linalg.solve(H, m.road_force_vector() @ road)
    # slowest transient decays as exp(-0.23 t): 60 s leaves < 1e-6 of it
    periods = int(math.ceil(60.0 * f_hz))
    run = rc.simulate(c, periods=periods)
    last = run.time >= run.time[-1] - 10.0 / f_hz
    for i in (0, 1, 2, 3):
        amp = _amplitude(run.time[last], run.states[last, i], w)
        assert amp == pytest.approx(abs(X[i]), rel=5e-3), (rc.models.halfcar.STATE_NAMES[i], amp, abs(X[i]))


def test_agrees_with_scipy_dop853_unilateral(cfg):
    """Nonlinear model with tire lift-off against scipy's DOP853 at rtol 1e-10 (independent integrator)."""
    c = cfg.replace({"nonlinear.kf2_cubic": 3e5, "nonlinear.kr2_cubic": 3e5, "nonlinear.tire_contact": "unilateral",
                     "road.frequency": 2.0, "road.amplitude": 0.08})
    m = HalfCar.from_config(c)
    T_end = 5.0
    ref = solve_ivp(lambda t, y: m.derivative(y, t), (0, T_end), np.zeros(8), method="DOP853", rtol=1e-10,
                    atol=1e-12, dense_output=True)
    assert ref.success
    for method, extra in (("rk4", {"solver.steps_per_period": 4000}),
                          ("dopri5", {"solver.rtol": 1e-10, "solver.atol": 1e-12})):
        run = rc.simulate(c.replace({"solver.method": method, **extra}), duration=T_end, window=(0.0, T_end))
        assert run.success
        # lift-off must actually happen in this case, or the test would not test the contact switch
        assert run.liftoff_fraction["front"] > 0.05
        yref = ref.sol(run.time).T
        scale = np.max(np.abs(yref), axis=0)
        err = np.max(np.abs(run.states - yref), axis=0) / scale
        assert np.all(err < 2e-6), (method, err)


def test_half_car_rk4_converges_at_order_four_against_16x_finer_run(cfg):
    c = cfg.replace({"nonlinear.kf2_cubic": 1e6, "nonlinear.kr2_cubic": 1e6, "nonlinear.cf2_cubic": 100.0,
                     "nonlinear.tire_contact": "bilateral"})
    periods = 10
    fine = rc.simulate(c.replace({"solver.steps_per_period": 16 * 400}), periods=periods, keep_trajectory=False)
    y_ref = fine.strobe_states[-1]
    spps = np.array([100, 200, 400])
    errs = []
    for spp in spps:
        run = rc.simulate(c.replace({"solver.steps_per_period": int(spp)}), periods=periods, keep_trajectory=False)
        errs.append(np.max(np.abs(run.strobe_states[-1] - y_ref) / np.max(np.abs(fine.strobe_states), axis=0)))
    slope = -np.polyfit(np.log(spps), np.log(errs), 1)[0]
    assert 3.7 < slope < 4.4, (errs, slope)


def test_actuator_forces_enter_with_opposite_signs_on_body_and_wheel(cfg):
    """Static response to constant actuator forces: +u lifts the body, pushes the wheel down; the moment acts."""
    from ridechaos.models.halfcar import rhs_actuated
    import numba

    @numba.njit
    def f(y, p, rp, uf, ur):
        out = np.empty(8)
        rhs_actuated(0.0, y, p, rp, uf, ur, out)
        return out

    m = HalfCar.from_config(cfg.replace({"road.amplitude": 0.0}))
    v = cfg.vehicle
    d = f(np.zeros(8), m.p, m.road.rp, 100.0, 0.0)
    assert d[4] == pytest.approx(100.0 / v.mb, rel=1e-12)
    assert d[5] == pytest.approx(-100.0 * v.lf / v.J, rel=1e-12)
    assert d[6] == pytest.approx(-100.0 / v.mf, rel=1e-12)
    d = f(np.zeros(8), m.p, m.road.rp, 0.0, 100.0)
    assert d[5] == pytest.approx(100.0 * v.lr / v.J, rel=1e-12)
    assert d[7] == pytest.approx(-100.0 / v.mr, rel=1e-12)
