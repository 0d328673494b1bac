"""Floquet multipliers of delayed loops: the discretised monodromy against exact and independent results."""

import numba
import numpy as np
import pytest
from scipy.special import lambertw

import ridechaos as rc
from ridechaos.control.floquet import controlled_floquet, pyragas_gain_map, segment_multipliers, upo_segment_loop
from ridechaos.control.history import delay_observer, hist_eval, history_start, make_history
from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.plugins import register_system
from ridechaos.integrate.rk import integrate_fixed
from ridechaos.integrate.tableau import RK4


@numba.njit(inline="always")
def _scalar_pyragas(t, y, system, out):
    """x' = a x + K (x(t - tau) - x(t)); system = (tag, H, scratch, (a, K, tau))."""
    p = system[3]
    hist_eval(system[1], t - p[2], system[2], 0, 1)
    out[0] = p[0] * y[0] + p[1] * (system[2][0] - y[0])


SCALAR = register_system("test_scalar_pyragas", _scalar_pyragas)


def test_scalar_pyragas_multipliers_against_lambert_w():
    """x' = a x + K (x(t - tau) - x(t)) has the characteristic roots lambda = a - K + W_k(K tau e^{(K - a) tau}) / tau
    (Lambert W, branch k), so its period-tau multipliers are exp(lambda tau).  a = 0.5, K = 1.2, tau = 1: the
    discretised monodromy (RK4, N = 64 steps per delay) gives the leading four to 1e-6.  The leading one stays
    real and > 1 (1.274, from e^0.5 uncontrolled): the odd-number limitation of delayed feedback (Nakajima,
    Phys. Lett. A 232 (1997) 207) - a real multiplier > 1 cannot be stabilised by any K."""
    a, K, tau, N = 0.5, 1.2, 1.0, 64
    h = tau / N
    H = make_history(1, tau, h, np.zeros(1))
    system = (SCALAR.tag, H, np.zeros(1), np.array([a, K, tau]))
    y = np.array([0.0])
    history_start(H, 0.0, y, np.zeros(1))
    integrate_fixed(system, delay_observer(H, Recorder(n_states=1).state), RK4, y, 0.0, h, N)  # the zero segment
    res = segment_multipliers(system, H, y, tau, h, N, k=4, n_outputs=0)
    lam = np.array([a - K + lambertw(K * tau * np.exp((K - a) * tau), k) / tau for k in (0, -1, 1, -2, 2)])
    mu = np.exp(lam * tau)
    mu = mu[np.argsort(-np.abs(mu))][:4]
    got = res.multipliers[:4]
    for z in mu:
        assert np.min(np.abs(got - z)) < 1e-6, (got, mu)
    assert not res.stable and abs(mu[0]) > 1  # K = 1.2 is not enough here: e^{0.242}


@pytest.mark.slow
def test_passive_loop_multipliers_equal_the_ode_floquet_multipliers():
    """Without delay dependence the discretised monodromy of the loop on a passive orbit has the ODE orbit's
    multipliers (orbits.find_periodic_orbit, variational equations) as its nonzero spectrum: 2.5 Hz, to 1e-5."""
    from ridechaos.analysis.orbits import find_periodic_orbit

    cfg = rc.default_config().replace({"road.frequency": 2.5})
    orb = find_periodic_orbit(cfg)
    assert orb.success
    loop, y, t, N = upo_segment_loop(cfg, orb.x0, "passive")
    res = segment_multipliers(loop.system, loop.H, y, t, loop.h, N, k=6)
    assert res.residual < 1e-8
    for z in orb.multipliers[:6]:
        assert np.min(np.abs(res.multipliers - z)) < 1e-5  # central differences, eps = 1e-6 relative


@pytest.mark.slow
def test_pyragas_stabilises_the_upo_non_invasively():
    """At 4.2 Hz (chaotic): the Pyragas loop's orbit is a period-1 UPO of the passive car (Newton on the passive
    stroboscopic map from the controlled orbit moves it by < 1e-6; its ODE multipliers include one outside the unit
    circle), the loop's multipliers are all inside, and on the gain map zero gain leaves the UPO unstable while the
    default gains stabilise it."""
    from ridechaos.analysis.orbits import find_periodic_orbit
    from ridechaos.control.closedloop import simulate_controlled

    cfg = rc.default_config().replace({"road.frequency": 4.2})
    run = simulate_controlled(cfg, "pyragas", metrics=False)
    x_ctrl = run.strobe_y[-1, :8]
    upo = find_periodic_orbit(cfg, guess=x_ctrl)
    assert upo.success and not upo.stable
    assert np.max(np.abs(upo.x0 - x_ctrl)) < 1e-6
    fl = controlled_floquet(cfg, "pyragas", k=6)
    assert fl.stable and fl.residual < 1e-6
    m = pyragas_gain_map(cfg, upo.x0, np.array([0.0, cfg.control.pyragas_kv_heave]),
                         np.array([0.0, cfg.control.pyragas_kv_pitch]), k=4)
    assert m[0, 0] == pytest.approx(np.max(np.abs(upo.multipliers)), rel=1e-6)
    assert m[0, 0] > 1 and m[1, 1] < 1
    assert m[1, 1] == pytest.approx(fl.max_abs, rel=1e-4)


def test_cli_stability_bad_input(capsys):
    from ridechaos.cli import main

    assert main(["stability", "--kv-heave", "0:1:3"]) == 2
    assert main(["stability", "--kv-heave", "0:1", "--kv-pitch", "0:1:2"]) == 2
    assert main(["stability", "--controller", "nope"]) == 2
    assert main(["stability", "--tau", "0.5:2:3"]) == 2
    assert main(["stability", "--tau", "0:2:3", "--kv-pitch", "0:1:2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and "--kv-pitch" in err[0] and "--kv-heave" in err[1] and "--controller" in err[2]
    assert "--tau" in err[3] and "--tau" in err[4]


@pytest.mark.slow
def test_cli_stability_json(capsys, tmp_path):
    """The design eigenvalues beside the paper's, the controlled multipliers and a 2 x 2 gain map."""
    import json

    from ridechaos.cli import main

    assert main(["stability", "--controller", "pyragas", "--kv-heave", "0:3000:2", "--kv-pitch", "0:1500:2",
                 "--out", str(tmp_path / "g.nc"), "--plot", str(tmp_path / "g.png"), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    heave = sorted(z[0] for z in out["sliding_error_eigenvalues"]["heave"])
    assert heave == pytest.approx([-7.87, -0.56], rel=1e-12)  # the defaults put the roots at the paper's values
    assert out["floquet"]["stable"] and out["gain_map"]["upo_max_abs_multiplier"] > 1
    assert 0 < out["gain_map"]["stable_fraction"] < 1
    assert (tmp_path / "g.nc").exists() and (tmp_path / "g.png").exists()


@pytest.mark.slow
def test_pyragas_delay_map():
    """tau = T with the default gains: the loop settles on the UPO (residual < 1e-6) with |mu| < 1, the same value as
    controlled_floquet; without pitch feedback the loop does not settle (chaotic: residual >> 1)."""
    from ridechaos.control.floquet import pyragas_delay_map

    cfg = rc.default_config().replace({"road.frequency": 4.2})
    T = 1 / 4.2
    m, res = pyragas_delay_map(cfg, np.array([0.0, cfg.control.pyragas_kv_pitch]), np.array([T, 1.2 * T]))
    assert res[1, 0] < 1e-6 and m[1, 0] < 1
    assert m[1, 0] == pytest.approx(controlled_floquet(cfg, "pyragas", k=4).max_abs, rel=1e-6)
    assert res[0, 0] > 1 and res[0, 1] > 1
    assert res[1, 1] < 1e-6 and m[1, 1] < 1  # tau = 1.2 T also stabilises a (nearby, invasive) orbit
