"""Robustness to plant uncertainty: the paper's +8 % mass test, the seeded Monte Carlo, the CLI."""

import json

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.cli import main
from ridechaos.control.robustness import PERTURBED_KEYS, mass_perturbed, random_plants, robustness

CHAOTIC = {"road.frequency": 4.2}

#: the full car's loop runs the reference kernel; the half car's is compared with it on the same kernel
EXACT_ONE = {"solver.trajectory": "exact"}


def test_mass_perturbation_scales_body_mass_and_inertia_only():
    cfg = rc.default_config()
    p = mass_perturbed(cfg)
    assert p.vehicle.mb == pytest.approx(1.08 * cfg.vehicle.mb, rel=1e-15)
    assert p.vehicle.J == pytest.approx(1.08 * cfg.vehicle.J, rel=1e-15)
    changed = [k for k in cfg.as_dict() if cfg[k] != p[k]]
    assert sorted(changed) == ["vehicle.J", "vehicle.mb"]


def test_monte_carlo_plants_are_seeded_and_bounded():
    cfg = rc.default_config()
    f1, p1 = random_plants(cfg, 50, 0.1, 7)
    f2, _ = random_plants(cfg, 50, 0.1, 7)
    f3, _ = random_plants(cfg, 50, 0.1, 8)
    assert np.array_equal(f1, f2) and not np.array_equal(f1, f3)
    assert f1.min() >= 0.9 and f1.max() <= 1.1 and f1.shape == (50, len(PERTURBED_KEYS))
    assert "vehicle.g" not in PERTURBED_KEYS and "vehicle.mb" in PERTURBED_KEYS
    k = PERTURBED_KEYS.index("vehicle.kf2")
    assert p1[3].vehicle.kf2 == pytest.approx(cfg.vehicle.kf2 * f1[3, k], rel=1e-15)
    assert p1[3].vehicle.g == cfg.vehicle.g


def test_cli_robustness_json_and_bad_input(capsys):
    assert main(["robustness", "--controller", "pyragas", "-n", "2", "--set", "control.on_periods=40",
                 "--set", "control.periods=80", "--no-fullcar", "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == "pyragas" and len(out["cases"]) == 2
    assert 0.0 <= out["success_rate"] <= 1.0
    assert {"success", "uncontrolled_periodic", "settling_time_s"} <= set(out["cases"][0])
    assert out["nominal"]["success"] is True
    assert main(["robustness", "--samples", "-1"]) == 2
    assert main(["robustness", "--controller", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--samples" in err[0] and "--controller" in err[1]


def test_cases_on_threads_give_the_results_of_one_thread():
    """The cases run on threads (the kernels release the GIL): two threads and one give the same verdicts and
    metrics, value for value, in the same order; the progress callback counts every case once."""
    cfg = rc.default_config().replace(CHAOTIC | {"control.on_periods": 40, "control.periods": 80})
    seen = []
    one = robustness(cfg, "pyragas", samples=3, fullcar=False, workers=1)
    two = robustness(cfg, "pyragas", samples=3, fullcar=False, workers=2, progress=lambda d, t: seen.append((d, t)))
    assert json.dumps(one.summary(), sort_keys=True, default=str) == json.dumps(two.summary(), sort_keys=True,
                                                                                  default=str)
    assert len(one.cases) == 3 and one.cases[0]["settling_time_s"] > 0
    assert seen == [(i, 5) for i in range(1, 6)]


def test_the_success_correlation_names_the_parameter_that_decides():
    """sensitivity(): Pearson's r of each factor with the 0/1 success (numpy's corrcoef as the oracle), largest
    |r| first, printed beyond 2/sqrt(n); a synthetic Monte Carlo whose success is decided by one factor, with
    another weakly involved, puts those two first and the others below the chance level."""
    from ridechaos.control.robustness import RobustnessResult

    rng = np.random.default_rng(5)
    n, m = 400, len(PERTURBED_KEYS)
    f = rng.uniform(0.9, 1.1, size=(n, m))
    f[:, 3] = 1.0  # a key the Monte Carlo did not scale
    ok = (f[:, 0] + 0.3 * f[:, 1] + 0.02 * rng.normal(size=n)) < 1.3
    cases = [{"success": bool(o), "uncontrolled_periodic": False, "settling_time_s": 1.0,
              "power_paper_eq14_w": {}, "run_completed": True} for o in ok]
    nominal = {"success": True, "settling_time_s": 1.0, "run_completed": True}
    res = RobustnessResult("pyragas", nominal, nominal, 1.08, cases, f, 0.1, 5)
    sens = res.sensitivity()
    assert list(sens)[:2] == [PERTURBED_KEYS[0], PERTURBED_KEYS[1]] and PERTURBED_KEYS[3] not in sens
    assert sens[PERTURBED_KEYS[0]] == pytest.approx(np.corrcoef(f[:, 0], ok)[0, 1], rel=1e-12) and sens[
        PERTURBED_KEYS[0]] < -0.8
    lim = res.summary()["success_correlation_threshold"]
    assert lim == pytest.approx(0.1) and all(abs(r) < 2.5 * lim for k, r in list(sens.items())[2:])
    assert f"{PERTURBED_KEYS[0]} (r = -" in res.text()
    few = RobustnessResult("pyragas", nominal, nominal, 1.08, cases[:5], f[:5], 0.1, 5)
    assert few.sensitivity() is None and "success_correlation" in few.summary()["undefined"]


def test_the_monte_carlo_as_one_ensemble_gives_the_full_runs_verdicts(tmp_path, capsys):
    """``robustness(..., ensemble=True)`` (``--ensemble``): the Monte Carlo plants as one controlled ensemble, in
    lanes for Pyragas.  Per case the full runs' verdicts (success, completed, already periodic), and the
    stroboscopic settling time computed from the full run's own stroboscopic samples (the lanes' samples are
    within 1e-12 of the scalar loop's, tests/test_lanes.py, so k T agrees exactly unless an error sits within
    1e-12 of the tolerance); the plants differ in it, so a Monte Carlo that drove the nominal car would fail.
    The nominal and mass cases are full runs either way; the ensemble's unmeasured values say why."""
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.control.robustness import ENSEMBLE_NO_SETTLING, strobe_settling

    cfg = rc.default_config().replace(CHAOTIC | {"control.on_periods": 40, "control.periods": 80,
                                                 "robustness.spread": 0.25})
    runs = robustness(cfg, "pyragas", samples=5, fullcar=False)
    ens = robustness(cfg, "pyragas", samples=5, fullcar=False, ensemble=True)
    assert ens.mode == "ensemble" and ens.kernel.startswith("lanes=") and runs.mode == "runs"
    assert ens.nominal == runs.nominal and ens.mass == runs.mass
    keys = ("success", "run_completed", "uncontrolled_periodic", "status")
    assert [{k: c[k] for k in keys} for c in ens.cases] == [{k: c[k] for k in keys} for c in runs.cases]
    tol = cfg.control.settle_tolerance
    _, plants = random_plants(cfg, 5, 0.25, cfg.robustness.seed)
    want = []
    for plant in plants:
        run = simulate_controlled(cfg, "pyragas", plant=plant)
        want.append(strobe_settling(run.strobe_y[run.strobe_t >= run.t_on - 1e-12, 0], tol, run.T))
    got = [c["settling_time_strobe_s"] for c in ens.cases]
    assert got == want and len(set(want)) > 1, (got, want)
    for c, r in zip(ens.cases, runs.cases):  # the per-step settling time is never before the sampled one
        if c["success"]:
            assert r["settling_time_s"] >= c["settling_time_strobe_s"] - 1.0 / cfg.road.frequency
            assert c["undefined"]["settling_time_s"] == ENSEMBLE_NO_SETTLING
            assert 0.0 <= c["force_rms_last_quarter_n"]["front"] < r["force_rms_n"]["front"]
    s = ens.summary()
    assert s["mode"] == "ensemble" and s["settling_time_strobe_s"]["median"] > 0
    assert s["settling_time_s"] is None and s["undefined"]["settling_time_s"] == ENSEMBLE_NO_SETTLING
    ds = ens.to_dataset()
    assert ds.attrs["monte_carlo_mode"] == "ensemble"
    assert ds["settling_time_s"].attrs["nan_meaning"] == ENSEMBLE_NO_SETTLING
    assert runs.to_dataset()["settling_time_s"].attrs["nan_meaning"] != ENSEMBLE_NO_SETTLING
    assert np.array_equal(ds["settling_time_strobe_s"].values, np.array(got), equal_nan=True)
    # verdicts of both kinds: at 1.2 Hz some plants are periodic without control and Pyragas leaves some
    # unconverged in 40 periods; with a tight divergence bound every run fails (before the switch-on: no metrics,
    # not a traceback), with the same status either way
    for extra, n in (({"road.frequency": 1.2, "control.on_periods": 100, "control.periods": 40,
                       "robustness.spread": 0.05}, 6),
                     ({"solver.divergence_bound": 0.5}, 2)):
        c2 = cfg.replace(extra)
        a = robustness(c2, "pyragas", samples=n, fullcar=False)
        b = robustness(c2, "pyragas", samples=n, fullcar=False, ensemble=True)
        va = [{k: c[k] for k in keys} for c in a.cases]
        assert va == [{k: c[k] for k in keys} for c in b.cases], extra
        if n == 6:
            assert {v["success"] for v in va} == {True, False} == {v["uncontrolled_periodic"] for v in va}
        else:
            assert not any(v["run_completed"] for v in va) and not a.completed and not b.completed
            assert "diverged" in va[0]["status"]
    # in chunks (the progress after each), the same cases
    import ridechaos.control.robustness as rob

    seen = []
    rob.ENSEMBLE_CHUNK, chunk = 2, rob.ENSEMBLE_CHUNK
    try:
        parts = robustness(cfg, "pyragas", samples=5, fullcar=False, ensemble=True,
                           progress=lambda d, t: seen.append((d, t)))
    finally:
        rob.ENSEMBLE_CHUNK = chunk
    assert json.dumps(parts.cases, default=str) == json.dumps(ens.cases, default=str)
    assert seen == [(1, 7), (2, 7), (4, 7), (6, 7), (7, 7)]
    # the command line: --ensemble, and the combinations it refuses (one line, exit 2)
    assert main(["robustness", "--controller", "pyragas", "-n", "3", "--ensemble", "--set", "control.on_periods=40",
                 "--set", "control.periods=80", "--set", "road.frequency=4.2", "--no-fullcar", "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "ensemble" and len(out["cases"]) == 3 and out["kernel"].startswith("lanes=")
    assert main(["robustness", "-n", "2", "--ensemble", "--lle", "--no-fullcar"]) == 2
    assert main(["robustness", "-n", "2", "--ensemble", "--set", "control.on_phase=1.0", "--no-fullcar"]) == 2
    assert main(["robustness", "-n", "2", "--ensemble", "--set", "control.periods=2", "--no-fullcar"]) == 2
    assert main(["robustness", "-n", "2", "--ensemble", "--set", "road.kind=bump", "--no-fullcar"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and "--lle" in err[0] and "on_phase" in err[1], err
    assert "control.periods" in err[2] and "road.kind" in err[3], err


@pytest.mark.slow
def test_paper_mass_test_fuzzy_controller_still_removes_the_chaos():
    """The source paper's robustness test: body mass and pitch inertia +8 % in the plant, the fuzzy sliding
    delayed controller unchanged (model terms nominal): at 4.2 Hz the stroboscopic samples still converge to
    one point (measured increment 4e-13 m).  Its closed-loop exponent is ~0, not < 0: the loop has a neutral
    family of periodic orbits (the error integral sets a constant force that e = x - x(t - T) cannot see;
    measured +0.012 1/s here, -0.04 nominal, against +0.14 to +0.24 for the chaotic passive car).  The fixed
    sign gain fails the same test (increments ~1e-2 m: docs/paper-notes.md)."""
    cfg = rc.default_config().replace(CHAOTIC)
    res = robustness(cfg, "fuzzy-sliding-delayed", samples=0, lle=True)
    assert res.nominal["run_completed"] and res.metrics_mass["strobe_converged"]
    assert not res.mass["uncontrolled_periodic"]
    assert abs(res.mass["largest_lyapunov_exponent"]) < 0.05
    sign = robustness(cfg, "sliding-delayed", samples=0)
    assert sign.nominal["success"] and not sign.mass["success"]


@pytest.mark.slow
def test_unmodeled_dynamics_full_car():
    """The half-car controllers on the 7-DOF full car (one law per side).  Equal tracks: the loop is the half-car
    loop (heave and pitch samples equal to 1e-10).  A left/right phase of 0.1 rad (roll excited, the full car
    still chaotic without control): Pyragas still removes the chaos, the fuzzy sliding delayed controller leaves
    a small irregular residual (stroboscopic increments ~5e-4, measured 2026-12-14: docs/paper-notes.md)."""
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.control.fullcar_loop import simulate_fullcar_controlled

    cfg = rc.default_config().replace(CHAOTIC)
    for name in ("pyragas", "fuzzy-sliding-delayed"):
        full = simulate_fullcar_controlled(cfg, name)
        half = simulate_controlled(cfg.replace(EXACT_ONE), name, metrics=False)
        assert full.chaos_removed and full.max_abs_roll == 0.0
        assert np.max(np.abs(full.strobe_y[:, :2] - half.strobe_y[:, :2])) < 1e-10
    res = robustness(cfg.replace({"robustness.fullcar_phases": "0.1"}), "pyragas", samples=0)
    assert res.fullcar[0]["success"] and not res.fullcar[0]["uncontrolled_periodic"]
    assert res.fullcar[0]["max_abs_roll_rad"] > 1e-3
    fz = robustness(cfg.replace({"robustness.fullcar_phases": "0.1"}), "fuzzy-sliding-delayed", samples=0)
    assert not fz.fullcar[0]["success"] and fz.fullcar[0]["strobe_increment_last"] < 0.01


@pytest.mark.slow
def test_full_car_with_actuator_lag_and_sensor_noise():
    """Actuator lag (5 Hz) on the full car: the loop still equals the half-car loop with the same lag (1e-10) and the
    chaos is removed.  Sensor noise (0.1 mm, 1 mm/s per step): Pyragas shrinks the chaotic attractor to a cloud of
    the noise's size (body spread <= 10x the noise); the passive car stays chaotic (spread >> 10x)."""
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.control.fullcar_loop import simulate_fullcar_controlled

    cfg = rc.default_config().replace(CHAOTIC | {"control.actuator_bandwidth": 5.0})
    full = simulate_fullcar_controlled(cfg, "pyragas")
    half = simulate_controlled(cfg.replace(EXACT_ONE), "pyragas", metrics=False)
    assert full.chaos_removed and np.max(np.abs(full.strobe_y[:, :2] - half.strobe_y[:, :2])) < 1e-10
    noisy = rc.default_config().replace(CHAOTIC | {"control.noise_position": 1e-4, "control.noise_velocity": 1e-3})
    r = simulate_fullcar_controlled(noisy, "pyragas")
    p = simulate_fullcar_controlled(noisy, "passive")
    assert r.noisy and r.chaos_removed and r.body_spread <= 10
    assert not p.chaos_removed and p.body_spread > 100
