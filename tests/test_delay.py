"""Delay-differential integration: the ring-buffer history in the ordinary RK4 kernel."""

import math

import numba
import numpy as np
import pytest

from ridechaos.control.history import delay_observer, hist_eval, history_start, make_history
from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.plugins import register_system
from ridechaos.integrate.rk import integrate_adaptive, integrate_fixed
from ridechaos.integrate.tableau import DOPRI5, RK4


@numba.njit(inline="always")
def _negative_feedback(t, y, system, out):
    """x'(t) = -x(t - 1); system = (tag, H, scratch)."""
    hist_eval(system[1], t - 1.0, system[2], 0, 1)
    out[0] = -system[2][0]


DDE = register_system("test_dde_negative_feedback", _negative_feedback)


def exact(t):
    """Method of steps for x' = -x(t - 1), x = 1 on [-1, 0]: on [k, k + 1] the solution is the polynomial
    p_k(t) = p_(k-1)(k) - int_k^t p_(k-1)(s - 1) ds (degree k + 1), built exactly with numpy.polynomial."""
    from numpy.polynomial import Polynomial as P

    p = P([1.0])  # on [-1, 0]
    k = -1
    while t > k + 1:
        k += 1
        shifted = p(P([-1.0, 1.0]))  # p(s - 1)
        q = -shifted.integ()
        p = q - q(k) + p(k)
    return float(p(t))


def solve(h, t_end=3.0, adaptive=False, rtol=1e-10):
    H = make_history(1, 1.0, h, np.ones(1), uniform=not adaptive, h_min=h / 50 if adaptive else None)
    system = (DDE.tag, H, np.zeros(1))
    y = np.ones(1)
    history_start(H, 0.0, y, np.array([-1.0]))
    obs = delay_observer(H, Recorder(n_states=1).state)
    if adaptive:  # segments ending on the breaking points t = k tau (discontinuity tracking)
        for k in range(int(math.ceil(t_end))):
            st = integrate_adaptive(system, obs, DOPRI5, y, float(k), min(k + 1.0, t_end), rtol=rtol, atol=rtol,
                                    h_max=h)
            assert st.success
    else:
        st = integrate_fixed(system, obs, RK4, y, 0.0, h, int(round(t_end / h)))
    assert st.success
    return y[0]


def test_method_of_steps_exact_values():
    """The reference itself, by hand: x = 1 - t on [0, 1], (t - 1)(t - 3) / 2 on [1, 2], x(3) = -1/6."""
    assert exact(0.5) == pytest.approx(0.5, abs=1e-15) and exact(1.5) == pytest.approx(-0.375, abs=1e-15)
    assert exact(2.0) == pytest.approx(-0.5, abs=1e-15) and exact(3.0) == pytest.approx(-1 / 6, abs=1e-15)


def test_rk4_with_hermite_history_has_order_four():
    """x' = -x(t - 1): the error at t = 8 against the method-of-steps solution falls as h^4
    (fitted order within [3.7, 4.3]; breaking points on the grid; up to t = 3 the solution is a cubic,
    which RK4 with cubic Hermite history reproduces to round-off)."""
    hs = np.array([1 / 5, 1 / 10, 1 / 20, 1 / 40])
    err = np.array([abs(solve(h, t_end=8.0) - exact(8.0)) for h in hs])
    order = np.polyfit(np.log(hs), np.log(err), 1)[0]
    assert 3.7 <= order <= 4.3, (order, err)
    assert err[-1] < 1e-8


def test_delay_off_the_step_grid():
    """tau = 1 is not a multiple of h = 1 / 10.5: still convergent (the breaking points fall inside
    steps, so the order drops; measured ~2); error below 1e-4 at h ~ 0.05."""
    hs = np.array([1 / 10.5, 1 / 20.5, 1 / 40.5])
    err = np.array([abs(solve(h, t_end=round(8.0 / h) * h) - exact(round(8.0 / h) * h)) for h in hs])
    assert np.all(np.diff(err) < 0) and err[1] < 1e-4


def test_adaptive_solver_with_dense_history():
    """DOPRI5 with variable steps and the binary-searched ring, stepping onto the breaking points
    t = k tau: x(8) to 1e-9 at rtol 1e-10 with h_max = 0.02.  The cubic Hermite history limits the
    accuracy to O(h_max^4) whatever the tolerance (measured 9.9e-9 at h_max = 0.05, 2.6e-10 at 0.02),
    so the step-size control alone does not bound the error: h_max must."""
    assert solve(0.02, t_end=8.0, adaptive=True) == pytest.approx(exact(8.0), abs=1e-9)
