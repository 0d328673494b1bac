"""Step-size controllers as plug-ins of the adaptive kernel (integrate/stepsize.py): the standard I controller
(the default; its outputs are unchanged, tests/test_golden.py), the PI controller of Hairer's DOPRI5, and a
controller registered from outside the package."""

import math

import numpy as np
import pytest

import ridechaos as rc
import ridechaos.simulation as sim
from ridechaos._jit import njit
from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.plugins import register_step_control, register_system, step_factor_of
from ridechaos.integrate.rk import integrate_adaptive
from ridechaos.integrate.stepsize import MAX_FACTOR, MIN_FACTOR, SAFETY, make_step_control
from ridechaos.integrate.tableau import DOPRI5

from .test_resume import Calls, interrupt_and_resume, same, small_pieces  # noqa: F401  (fixture)


@njit(inline="always")
def _relax_rhs(t, y, system, out):
    lam = system[1][0]
    out[0] = -lam * (y[0] - math.cos(t))


RELAX = register_system("test_relaxation", _relax_rhs)


def _exact(t, lam):
    """y' = -lam (y - cos t), y(0) = 1: y = (lam^2 cos t + lam sin t) / (lam^2 + 1) + e^(-lam t) / (lam^2 + 1)."""
    return (lam**2 * math.cos(t) + lam * math.sin(t) + math.exp(-lam * t)) / (lam**2 + 1)


def _run(lam, rtol, control):
    y = np.array([1.0])
    st = integrate_adaptive((RELAX.tag, np.array([lam])), Recorder(n_states=1).state, DOPRI5, y, 0.0, 10.0,
                            rtol=rtol, atol=rtol * 1e-2, h_max=1.0, control=control)
    return st, float(y[0])


@pytest.mark.parametrize("lam", [1e3, 1e4])
def test_pi_controller_removes_the_step_oscillation_of_a_stiff_problem(lam):
    """On y' = -lam (y - cos t) the explicit method's step is bounded by stability (|h lam| < 3.3 for DOPRI5):
    the I controller oscillates around that bound and rejects about a sixth of its steps; the PI controller
    holds it (Hairer & Wanner, Solving ODE II, sec. IV.2, Fig. 2.3).  Measured 2026-12-21: 485 against 1
    rejections (lam = 1e3), 5016 against 4 (lam = 1e4); asserted: at most 5 % of the I controller's, and both
    within 20 rtol of the exact solution."""
    rtol = 1e-3
    st_i, y_i = _run(lam, rtol, make_step_control("standard"))
    st_pi, y_pi = _run(lam, rtol, make_step_control("pi"))
    assert st_i.code == 0 and st_pi.code == 0
    assert st_i.rejected > 0.1 * st_i.steps
    assert st_pi.rejected <= 0.05 * st_i.rejected
    ref = _exact(10.0, lam)
    assert abs(y_i - ref) < 20 * rtol * abs(ref) and abs(y_pi - ref) < 20 * rtol * abs(ref)


@njit(cache=False)
def _factor_standard(ctrl, err, expo, accepted, just_rejected):
    return step_factor_of(ctrl, err, expo, accepted, just_rejected)


def test_standard_controller_is_the_textbook_factor():
    """0.9 err^(-1/5) clipped to [0.2, 10] (Hairer, Norsett & Wanner, Solving ODE I, II.4 (4.13)), no increase
    after a rejection, 0.2 on a non-finite error."""
    ctrl = make_step_control("standard")
    for err in (1e-12, 1e-3, 0.3, 1.0):  # accepted
        want = min(MAX_FACTOR, SAFETY * err ** -0.2)
        assert _factor_standard(ctrl, err, -0.2, True, False) == pytest.approx(want, rel=1e-15)
    for err in (2.0, 1e4):  # rejected
        want = max(MIN_FACTOR, SAFETY * err ** -0.2)
        assert _factor_standard(ctrl, err, -0.2, False, False) == pytest.approx(want, rel=1e-15)
    assert _factor_standard(ctrl, 0.0, -0.2, True, False) == MAX_FACTOR
    assert _factor_standard(ctrl, 1e-3, -0.2, True, True) == 1.0
    assert _factor_standard(ctrl, math.inf, -0.2, False, False) == MIN_FACTOR


@pytest.mark.slow
def test_pi_memory_survives_a_checkpoint(cfg, tmp_path, monkeypatch, small_pieces):
    """An adaptive run with the PI controller interrupted and resumed from its checkpoint equals the
    uninterrupted run bit for bit (the controller's memory err_prev is saved with the run)."""
    c = cfg.replace({"solver.method": "dopri5", "solver.step_control": "pi"})
    ref = rc.simulate(c, periods=10, output_stride=3)
    assert ref.success
    assert not same(ref.states, rc.simulate(cfg.replace({"solver.method": "dopri5"}), periods=10,
                                            output_stride=3).states)
    small_pieces(200)
    calls = Calls(monkeypatch, sim, "integrate_adaptive")
    ck = tmp_path / "ck.npz"
    run = lambda path: rc.simulate(c, periods=10, output_stride=3, checkpoint=str(path), checkpoint_every_s=0)
    res, _ = interrupt_and_resume(run, calls, ck, stop=4)
    assert res.resumed_at_step > 0
    assert same(res.states, ref.states) and res.status.rejected == ref.status.rejected


@njit(inline="always")
def _halving(ctrl, err, expo, accepted, just_rejected):
    """A deliberately crude controller: double after an accepted step, halve after a rejection."""
    ctrl[1][0] += 1.0
    return 2.0 if accepted else 0.5


def test_a_controller_registered_outside_the_package_runs():
    spec = register_step_control("test_halving", _halving)
    ctrl = (spec.tag, np.zeros(1))
    st, y = _run(1.0, 1e-8, ctrl)
    assert st.code == 0 and abs(y - _exact(10.0, 1.0)) < 1e-6
    assert ctrl[1][0] == st.steps + st.rejected  # called once per trial step
