"""Stability boundaries of controlled orbits (control/boundary.py): against the exact domain of Pyragas control of a
flip orbit, against the passive car's period doublings, and against direct simulation of the delay loop."""

import math

import numba
import numpy as np
import pytest
from scipy.optimize import brentq

import ridechaos as rc
from ridechaos.control.boundary import continue_boundary, critical_kind
from ridechaos.control.floquet import segment_multipliers
from ridechaos.control.history import delay_observer, hist_eval, history_start, make_history
from ridechaos.errors import ConfigError
from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.plugins import register_system
from ridechaos.integrate.rk import integrate_fixed
from ridechaos.integrate.tableau import RK4


@numba.njit(inline="always")
def _rotating_pyragas(t, y, system, out):
    """z' = (a + i pi / T) z + K (z(t - T) - z(t)) in real form; system = (tag, H, scratch, (a, w, K, T))."""
    p = system[3]
    hist_eval(system[1], t - p[3], system[2], 0, 2)
    a, w, k = p[0], p[1], p[2]
    out[0] = a * y[0] - w * y[1] + k * (system[2][0] - y[0])
    out[1] = w * y[0] + a * y[1] + k * (system[2][1] - y[1])


ROTATING = register_system("test_rotating_pyragas", _rotating_pyragas)
T, N = 1.0, 64


def _rotating(p, x_guess):
    """The loop's leading multipliers on its orbit z = 0 (a flip orbit of multiplier -e^{aT} without control)."""
    a, k = p
    h = T / N
    H = make_history(2, T, h, np.zeros(2))
    system = (ROTATING.tag, H, np.zeros(2), np.array([a, math.pi / T, k, T]))
    y = np.zeros(2)
    history_start(H, 0.0, y, np.zeros(2))
    integrate_fixed(system, delay_observer(H, Recorder(n_states=2).state, 0), RK4, y, 0.0, h, N)
    return segment_multipliers(system, H, y, T, h, N, k=6, n_outputs=0).multipliers, np.zeros(2)


def _just_upper(a):
    """The exact upper end of the domain of control for aT < 2 (Just et al., PRL 78 (1997) 203): with the
    multiplier -e^{i phi}, a = K (1 + cos phi) and phi / T = K sin phi, so phi = aT tan(phi / 2) and
    K = a / (1 + cos phi)."""
    phi = brentq(lambda f: a * T * math.tan(f / 2) - f, 1e-9, math.pi - 1e-12)
    return a / (1 + math.cos(phi))


def test_flip_orbit_boundary_against_the_exact_domain_of_control():
    """z' = (a + i pi/T) z + K (z(t - T) - z(t)): its orbit z = 0 has the multiplier -e^{aT} (a flip orbit), and
    Pyragas control holds it for a/2 < K < K_max(a) when aT < 2 (Just et al. 1997; characteristic equation
    Lambda = a + i pi/T - K (1 - e^{-Lambda T})).  The continued boundary in (a, K):

    * its flip part is K = a/2, to 1e-6 (the loop's RK4 discretisation, N = 64, gives the multipliers to ~1e-6);
    * its Neimark-Sacker part is K_max(a), to 1e-4 (measured 1e-5);
    * the two meet at the 1:2 resonance (a, K) = (2/T, 1/T), to 1e-3 (measured 2e-5);
    * the strong resonances: 1:4 where phi = pi/2, (pi/2, pi/2) / T, and 1:3 where phi = pi/3,
      (pi/sqrt 3, 2 pi/(3 sqrt 3)) / T, to 1e-4 (measured 5e-8 and 7e-8: refined by the secant in the angle)."""
    c = continue_boundary(_rotating, (1.0, 0.5), keys=("a", "K"), box=((0.2, 3.0), (0.0, 6.0)))
    assert c.success and c.kind == "stability-boundary"
    assert set(c.critical) == {"flip", "neimark-sacker"}
    assert "left the box" in c.message
    flip = c.critical == "flip"
    a, k = c.p[:, 0], c.p[:, 1]
    assert np.max(np.abs(k[flip] - a[flip] / 2)) < 1e-6
    ns = ~flip & (a < 1.99)
    assert ns.sum() >= 10
    assert np.max(np.abs(k[ns] - np.array([_just_upper(v) for v in a[ns]]))) < 1e-4
    assert np.all(a[ns] < 2.0) and np.min(a) < 0.3 and np.max(k) > 5.5  # both ends reach the box (a step of the edge)
    got = {q.kind: q for q in c.codim2}
    assert set(got) == {"1:2 resonance", "1:3 resonance", "1:4 resonance"}, [q.kind for q in c.codim2]
    assert all(q.refined for q in c.codim2)
    assert np.allclose(got["1:2 resonance"].p, (2 / T, 1 / T), atol=1e-3)
    assert np.allclose(got["1:4 resonance"].p, (math.pi / 2, math.pi / 2), atol=1e-4)
    assert np.allclose(got["1:3 resonance"].p, (math.pi / math.sqrt(3), 2 * math.pi / (3 * math.sqrt(3))), atol=1e-4)


def test_critical_kind():
    assert critical_kind(np.array([-1.0 + 0j, 0.5]))[0] == "flip"
    assert critical_kind(np.array([0.2, 1.01 + 0j]))[0] == "fold"
    kind, theta = critical_kind(np.array([0.1, np.exp(2j), np.exp(-2j)]))
    assert kind == "neimark-sacker" and theta == pytest.approx(2.0, rel=1e-12)
    # a double real multiplier that Arnoldi returns as a pair with an imaginary part at its tolerance
    assert critical_kind(np.array([-1 + 1e-7j, -1 - 1e-7j]))[0] == "flip"


@pytest.mark.slow  # 39 s cold (its own loop kernels)
def test_segment_loop_holds_the_orbit_where_the_period_is_an_ulp_off_the_grid():
    """At 4.19 Hz, N h falls one ulp short of T, so the controlled period's first stage reads the history just
    before t = 0.  That must be the orbit, not the constant 0 history: the Pyragas loop (tau = T) then stays on the
    passive orbit for a period to 1e-8 (it moved by 2.4e-4 before the fix)."""
    from ridechaos.analysis.orbits import shoot
    from ridechaos.control.common import N_CL_OUTPUTS
    from ridechaos.control.floquet import upo_segment_loop
    from ridechaos.models.halfcar import HalfCar

    cfg = rc.default_config().replace({"road.frequency": 4.19})
    model = HalfCar.from_config(cfg)
    orb = shoot(model.system, np.zeros(8), period=model.road.period, steps_per_period=cfg.solver.steps_per_period)
    assert orb.success
    loop, y, t0, n = upo_segment_loop(cfg, orb.x0, "pyragas")
    assert n * loop.h < loop.tau  # the case of the fix
    obs = delay_observer(loop.H, Recorder(n_states=loop.n).state, N_CL_OUTPUTS)
    integrate_fixed(loop.system, obs, RK4, y, t0, loop.h, n)
    assert np.max(np.abs(y[:8] - orb.x0)) < 1e-8


def _car_boundary():
    from ridechaos.control.boundary import boundary_study

    cfg = rc.default_config().replace({"road.frequency": 4.2, "control.pyragas_kv_heave": 0.0})
    return cfg, boundary_study(cfg, "pyragas", x="control.pyragas_kv_pitch", y="road.frequency", start=0, stop=1500,
                               scan_points=5, x_range=(-200, 1500), y_range=(3.9, 4.7), max_points=80)


@pytest.mark.slow
def test_car_boundary_meets_the_passive_doublings_and_direct_simulation():
    """Pyragas on the pitch rate only (heave gain 0), tau = T, on the period-1 orbit of the default car, in
    (kv_pitch, frequency):

    * at kv_pitch = 0 the loop is the passive car, so the boundary crosses kv_pitch = 0 at the period doublings
      that `continue` finds on the passive branch (independent: the ODE's variational monodromy): the loop's
      largest multiplier there is 1 to 1e-6 (measured 7e-8) and crosses 1 within 1e-4 Hz; the curve's points,
      linearly interpolated to kv_pitch = 0 (points ~0.02 Hz apart), within 1e-3 Hz;
    * the control is lost by a flip all along it, and needs at most ~300 N m s/rad (the curve's nose);
    * on each side of a curve point, a direct simulation of the delay loop from the orbit plus 1e-6 grows or decays
      per period as the loop's largest multiplier says (to 2e-3: the 80-period window still holds a share of
      the next multiplier), across 1 from the right side."""
    from ridechaos.analysis.continuation import continue_orbits
    from ridechaos.analysis.orbits import shoot
    from ridechaos.control.common import N_CL_OUTPUTS
    from ridechaos.control.floquet import upo_segment_loop
    from ridechaos.models.halfcar import HalfCar

    cfg, res = _car_boundary()
    assert len(res.curves) == 1
    c = res.curves[0]
    assert c.success and set(c.critical) == {"flip"}
    assert 250 < c.p[:, 0].max() < 350
    k, f = c.p[:, 0], c.p[:, 1]
    crossings = sorted(f[i] + (f[i + 1] - f[i]) * (0 - k[i]) / (k[i + 1] - k[i])
                       for i in range(len(k) - 1) if k[i] * k[i + 1] < 0)
    br = continue_orbits(cfg, param="road.frequency", start=3.9, stop=4.7)
    pd = sorted(b.p for b in br.bifurcations if b.kind == "period-doubling")
    assert len(crossings) == 2 and len(pd) == 2
    assert np.allclose(crossings, pd, atol=1e-3), (crossings, pd)
    from ridechaos.control.boundary import LoopBoundary

    ev = LoopBoundary(cfg, "pyragas", ("control.pyragas_kv_pitch", "road.frequency"), c.x[0])
    for fp in pd:  # the loop's largest multiplier at kv_pitch = 0 is 1 there, and crosses 1 within 1e-4 Hz
        x = c.x[int(np.argmin(np.abs(f - fp) + 1e9 * (k * k > 1e4)))]
        g = [float(np.max(np.abs(ev(np.array([0.0, fp + df]), x)[0]))) - 1 for df in (-1e-4, 0.0, 1e-4)]
        assert abs(g[1]) < 1e-6 and g[0] * g[2] < 0, (fp, g)

    j = int(np.argmin(np.abs(f - 4.3)))
    kv, fj = c.p[j]
    for factor in (0.8, 1.2):
        c2 = cfg.replace({"road.frequency": float(fj), "control.pyragas_kv_pitch": float(factor * kv)})
        model = HalfCar.from_config(c2)
        orb = shoot(model.system, c.x[j], period=model.road.period, steps_per_period=400)
        loop, y, t0, n = upo_segment_loop(c2, orb.x0, "pyragas")
        rho = float(np.max(np.abs(LoopBoundary(c2, "pyragas", ("control.pyragas_kv_pitch", "road.frequency"),
                                               orb.x0)(np.array([factor * kv, fj]), orb.x0)[0])))
        y[:8] += 1e-6
        obs = delay_observer(loop.H, Recorder(n_states=loop.n).state, N_CL_OUTPUTS)
        d, t = [], t0
        for _ in range(160):
            integrate_fixed(loop.system, obs, RK4, y, t, loop.h, n)
            t += n * loop.h
            d.append(np.linalg.norm(y[:8] - orb.x0))
        growth = (d[-1] / d[80]) ** (1 / 79)
        assert growth == pytest.approx(rho, abs=2e-3)
        assert (growth > 1) == (factor < 1) and (rho > 1) == (factor < 1)


@pytest.mark.slow  # about 50 s cold: the first compile of the boundary's loop machinery in the suite
def test_boundary_refuses_an_invasive_loop():
    from ridechaos.control.boundary import boundary_study

    cfg = rc.default_config().replace({"road.frequency": 4.2, "control.tau": 0.3})
    with pytest.raises(ConfigError, match="invasive"):
        boundary_study(cfg, "pyragas", x="control.pyragas_kv_pitch", y="road.frequency", start=0, stop=1500,
                       scan_points=3)


def test_boundary_refuses_bad_keys():
    from ridechaos.control.boundary import boundary_study

    with pytest.raises(ConfigError, match="not a numeric"):
        boundary_study(rc.default_config(), "pyragas", x="control.pyragas_signals", y="road.frequency", start=0,
                       stop=1)
    with pytest.raises(ConfigError, match="--start/--stop"):
        boundary_study(rc.default_config(), "pyragas", x="control.pyragas_kv_pitch", y="road.frequency")


@pytest.mark.slow  # 46 s cold (the boundary scan's compile); its refusals stay in the default suite
def test_cli_curves_controller(tmp_path, capsys):
    """`curves --controller`: the boundary near 4.2 Hz as NetCDF (with the critical kinds), JSON and a figure."""
    import json

    import xarray as xr

    from ridechaos.cli import main

    out, fig = tmp_path / "b.nc", tmp_path / "b.png"
    assert main(["curves", "--controller", "pyragas", "--x", "control.pyragas_kv_pitch", "--y", "road.frequency",
                 "--set", "road.frequency=4.2", "--set", "control.pyragas_kv_heave=0", "--start", "0", "--stop",
                 "600", "--scan-points", "3", "--y-range", "4.17:4.23", "--x-range", "0:600", "--max-points", "4",
                 "--out", str(out), "--plot", str(fig), "--json", "-q"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["success"] and js["curves"][0]["kind"] == "stability-boundary" and js["curves"][0]["critical"] == ["flip"]
    assert 150 < js["starts"][0]["control.pyragas_kv_pitch"] < 300
    ds = xr.load_dataset(out)
    assert set(ds["critical_kind"].values) == {"flip"} and ds.attrs["x_key"] == "control.pyragas_kv_pitch"
    assert fig.stat().st_size > 0


def test_cli_curves_controller_refusals(capsys):
    """`curves --controller`: the options it does not take, an unknown controller and a missing range are refused
    with exit 2 and a one-line error each, before anything is computed."""
    from ridechaos.cli import main

    capsys.readouterr()
    for extra in (["--kind", "pd"], ["--k", "2"], ["--scan-points", "1"]):
        assert main(["curves", "--controller", "pyragas", "--x", "control.pyragas_kv_pitch", "--y", "road.frequency",
                     "--start", "0", "--stop", "600", *extra]) == 2
    assert main(["curves", "--controller", "nope", "--start", "0", "--stop", "1"]) == 2
    assert main(["curves", "--controller", "pyragas", "--x", "control.pyragas_kv_pitch"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and "--kind" in err[0] and "--k" in err[1] and "--scan-points" in err[2]
    assert "--controller" in err[3] and "--start/--stop" in err[4]
