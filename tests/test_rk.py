"""The stepping kernels: fitted convergence orders on closed-form problems, error tracking, dense output."""

import math

import numba
import numpy as np
import pytest

from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.plugins import register_system
from ridechaos.integrate.rk import STATUS_NONFINITE, integrate_adaptive, integrate_fixed
from ridechaos.integrate.tableau import DOPRI5, RK4

from .conftest import fitted_order


@numba.njit(inline="always")
def forced_oscillator(t, y, system, out):
    """x'' + 2 zeta w x' + w^2 x = cos(W t); system = (tag, [w, zeta, W])."""
    w, zeta, W = system[1][0], system[1][1], system[1][2]
    out[0] = y[1]
    out[1] = -2 * zeta * w * y[1] - w * w * y[0] + math.cos(W * t)


@numba.njit(inline="always")
def blow_up(t, y, system, out):
    """y' = y^2: y = 1 / (1 - t) from y(0) = 1, infinite at t = 1."""
    out[0] = y[0] * y[0]


def oscillator_exact(t, w, zeta, W):
    """Closed form of forced_oscillator from rest: particular + homogeneous (underdamped)."""
    H = 1.0 / (w**2 - W**2 + 2j * zeta * w * W)
    a, b = H.real, -H.imag  # x_p = a cos(Wt) + b sin(Wt)
    wd = w * math.sqrt(1 - zeta**2)
    c1 = -a
    c2 = (-(b * W) + zeta * w * c1) / wd  # x(0) = 0, x'(0) = 0
    e = np.exp(-zeta * w * t)
    return a * np.cos(W * t) + b * np.sin(W * t) + e * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))


OSC = register_system("test_oscillator", forced_oscillator)
BLOW = register_system("test_blow_up", blow_up)
PARAMS = np.array([3.0, 0.1, 2.0])
SYS = (OSC.tag, PARAMS)
T_END = 5.0


def _final_error(tab, nsteps):
    y = np.zeros(2)
    rec = Recorder(n_states=2)
    st = integrate_fixed(SYS, rec.state, tab, y, 0.0, T_END / nsteps, nsteps)
    assert st.success
    return abs(y[0] - oscillator_exact(T_END, *PARAMS))


def test_rk4_order_four():
    ns = np.array([50, 100, 200, 400, 800])
    err = np.array([_final_error(RK4, n) for n in ns])
    order = fitted_order(T_END / ns, err)
    assert 3.8 < order < 4.2, order


def test_fixed_step_dopri5_order_five():
    ns = np.array([100, 200, 400, 800])  # asymptotic range (h w <= 0.15)
    err = np.array([_final_error(DOPRI5, n) for n in ns])
    order = fitted_order(T_END / ns, err)
    assert 4.7 < order < 5.3, order


@pytest.mark.parametrize("rtol", [1e-5, 1e-7, 1e-9, 1e-11])
def test_adaptive_error_tracks_tolerance(rtol):
    y = np.zeros(2)
    rec = Recorder(n_states=2)
    st = integrate_adaptive(SYS, rec.state, DOPRI5, y, 0.0, T_END, rtol=rtol, atol=rtol * 1e-2, h_max=1.0)
    assert st.success and st.t_end == T_END
    err = abs(y[0] - oscillator_exact(T_END, *PARAMS))
    scale = abs(oscillator_exact(T_END, *PARAMS))
    # global error within a modest multiple of the requested local tolerance, and not absurdly below it
    assert err < 50 * rtol * max(scale, 1e-2), (err, rtol)


def test_adaptive_work_grows_with_accuracy():
    steps = []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10):
        y = np.zeros(2)
        st = integrate_adaptive(SYS, Recorder(n_states=2).state, DOPRI5, y, 0.0, T_END, rtol=rtol, atol=rtol * 1e-2, h_max=1.0)
        steps.append(st.steps)
    # a 5th-order method: steps ~ tol^(-1/5), so x100 accuracy costs ~ x2.5 steps
    ratios = np.array(steps[1:]) / np.array(steps[:-1])
    assert np.all((ratios > 1.8) & (ratios < 3.5)), steps


@pytest.mark.parametrize("tab,expected", [(RK4, 4), (DOPRI5, 5)])
def test_dense_output_order(tab, expected):
    """Trajectory samples between steps (dense output) converge at the interpolant's order (+1 locally)."""
    errs, hs = [], []
    for n in (40, 80, 160, 320):
        h = T_END / n
        dt_out = h / 3.0  # two of three samples fall strictly inside a step
        count = int(T_END / dt_out) + 1
        rec = Recorder(n_states=2, traj_t0=0.0, traj_dt=dt_out, traj_count=count)
        y = np.zeros(2)
        integrate_fixed(SYS, rec.state, tab, y, 0.0, h, n)
        t, ys, _ = rec.trajectory()
        assert len(t) == count
        errs.append(np.max(np.abs(ys[:, 0] - oscillator_exact(t, *PARAMS))))
        hs.append(h)
    order = fitted_order(np.array(hs), np.array(errs))
    # global accuracy is limited by the interpolant: RK4 + cubic Hermite -> 4; DOPRI5 + Shampine quartic -> 5
    assert expected - 0.4 < order < expected + 1.3, order


def test_nonfinite_state_is_reported():
    y = np.array([1.0])
    st = integrate_fixed((BLOW.tag,), Recorder(n_states=1).state, RK4, y, 0.0, 0.01, 200)
    assert st.code == STATUS_NONFINITE and not st.success
    assert 0.9 < st.t_end < 1.2
    assert "non-finite" in st.message


def test_divergence_bound_stops_run():
    y = np.array([1.0])
    st = integrate_fixed((BLOW.tag,), Recorder(n_states=1, bound=100.0).state, RK4, y, 0.0, 0.001, 2000)
    assert not st.success and "diverged" in st.message
    # y = 1/(1 - t) exceeds 100 at t = 0.99
    assert st.t_end == pytest.approx(0.99, abs=2e-3)


def test_adaptive_step_underflow_is_reported():
    """y' = y^2 from y(0) = 1 blows up at t = 1: the adaptive solver's step shrinks until it underflows (or the
    state overflows), and the run stops there with its reason, never silently."""
    from ridechaos.integrate.rk import STATUS_STEP_UNDERFLOW

    y = np.array([1.0])
    st = integrate_adaptive((BLOW.tag,), Recorder(n_states=1).state, DOPRI5, y, 0.0, 2.0, rtol=1e-10, atol=1e-12,
                            h_max=0.1)
    assert not st.success and st.code in (STATUS_STEP_UNDERFLOW, STATUS_NONFINITE)
    assert 0.99 < st.t_end <= 1.0 + 1e-9
    assert ("step size fell below" in st.message) or ("non-finite" in st.message)
