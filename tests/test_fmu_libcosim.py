"""The exported FMU under a second importer: libcosim, the Open Simulation Platform's co-simulation library (C++,
loading FMUs through Modelon's FMI Library), by its Python binding libcosimpy.  Nothing of fmpy is used here, so
these runs check the FMU against an importer written independently of the one test_fmu.py uses.

libcosim keeps time in whole nanoseconds: the runs are at forcing frequencies whose RK4 step h = 1 / (f spp) is a
whole number of nanoseconds (2.5 Hz: 1 ms; 4.0 Hz: 625 us), so each communication step is a whole number of the
FMU's internal steps and its run lies on ridechaos's time grid."""

import platform
import shutil

import numpy as np
import pytest

import ridechaos as rc

if platform.system() != "Linux" or platform.machine() != "x86_64":  # libcosimpy's wheels: manylinux x86_64
    pytest.skip("libcosimpy has wheels for Linux x86_64 only", allow_module_level=True)
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")

STATES = ["x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r"]


def exact(cfg):
    """The configuration on the exact single-trajectory kernel: the FMU's C is bit for bit with it (the
    default ``solver.trajectory = "fast"`` rounds otherwise, tests/test_registers.py)."""
    return cfg.replace({"solver.trajectory": "exact"})


def _step_ns(cfg, every=1):
    """The communication step [ns]: ``every`` RK4 steps, which must be a whole number of nanoseconds."""
    h_ns = 1e9 / (cfg.road.frequency * cfg.solver.steps_per_period)
    assert h_ns == round(h_ns), "the test's frequency must give a whole-nanosecond step"
    return int(round(h_ns)) * every


def _libcosim_run(path, step_ns, n_steps, start=None, outputs=STATES):
    """Run the FMU ``n_steps`` communication steps under libcosim (parameters ``start`` set as initial values);
    the outputs at t = 0, step, ..., n_steps step as an (n_steps + 1, len(outputs)) array."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=step_ns)
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(path), instance_name="car"))
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=idx)}
    for name, value in (start or {}).items():
        assert ex.real_initial_value(slave_index=idx, variable_reference=vr[name], value=float(value))
    obs = CosimObserver.create_time_series(buffer_size=n_steps + 16)
    assert ex.add_observer(observer=obs)
    for name in outputs:
        assert obs.start_time_series(idx, vr[name], CosimVariableType.REAL)
    assert ex.simulate_until(target_time=n_steps * step_ns)
    Y = np.full((n_steps + 1, len(outputs)), np.nan)
    for j, name in enumerate(outputs):
        tp, _, val = obs.time_series_real_samples(idx, vr[name], from_step=0, sample_count=n_steps + 8)
        k = np.asarray(tp, dtype=np.int64) // step_ns  # by the samples' own time points (ns)
        Y[k, j] = val
    return Y


def _export(tmp_path, cfg, controller="passive", name="car.fmu"):
    from ridechaos.fmu.export import export_fmu

    return export_fmu(cfg, tmp_path / name, controller=controller)


def _rel(Y, ref):
    ok = np.isfinite(Y[:, 0])  # libcosimpy's reader drops the last sample (its count of step 0): compare the rest
    assert ok.sum() >= Y.shape[0] - 1 and ok[0]
    return np.max(np.abs(Y[ok] - ref[ok]) / np.max(np.abs(ref), axis=0))


@pytest.mark.parametrize("f, extra", [(2.5, {}), (4.0, {"stops.enabled": True, "road.amplitude": 0.1})])
def test_passive_fmu_under_libcosim_equals_simulate(tmp_path, f, extra):
    """libcosim's run of the passive FMU (built-in sine road, one communication step per RK4 step, 50 periods)
    against `ridechaos simulate`: to 1e-12 relative (measured: bit for bit, the stops included)."""
    cfg = rc.default_config().replace({"road.frequency": f, **extra})
    n = 50 * cfg.solver.steps_per_period
    Y = _libcosim_run(_export(tmp_path, cfg), _step_ns(cfg), n)
    assert _rel(Y, rc.simulate(exact(cfg), periods=50).states) <= 1e-12


def test_libcosim_sets_parameters_and_steps_in_multiples_of_h(tmp_path):
    """A parameter set by libcosim's initial values (body mass 1274.4 kg, the paper's +8 %) reaches the model: the
    run equals `ridechaos simulate` with that mass to 1e-12; and a communication step of 5 RK4 steps gives the same
    states at its points as one of 1 (the built-in road lies on the grid whatever the step)."""
    cfg = rc.default_config()
    path = _export(tmp_path, cfg)
    n = 20 * cfg.solver.steps_per_period
    heavy = _libcosim_run(path, _step_ns(cfg), n, start={"vehicle.mb": 1274.4})
    run = rc.simulate(exact(cfg.replace({"vehicle.mb": 1274.4})), periods=20)
    assert _rel(heavy, run.states) <= 1e-12
    assert _rel(heavy, rc.simulate(exact(cfg), periods=20).states) > 1e-3  # the mass did change the run
    fine = _libcosim_run(path, _step_ns(cfg), n)
    coarse = _libcosim_run(path, _step_ns(cfg, 5), n // 5)
    ok = np.isfinite(coarse[:, 0])
    assert np.array_equal(coarse[ok], fine[::5][ok])


@pytest.mark.parametrize("controller, extra", [("pyragas", {}), ("pyragas", {"control.force_limit": 150.0,
                                                                             "control.on_phase": 1.0}),
                                               ("skyhook", {})])
def test_controlled_fmu_under_libcosim_equals_the_closed_loop(tmp_path, controller, extra):
    """The controller's FMU under libcosim at 4.0 Hz (20 periods off, 30 on; saturated and switched on
    mid-period in the second case) against `simulate_controlled`: the states to 1e-12 relative (fmpy gives the
    same; measured bit for bit but for Pyragas's closed-form gain inverse, ~1e-15)."""
    from ridechaos.control.closedloop import simulate_controlled

    cfg = rc.default_config().replace({"road.frequency": 4.0, "control.on_periods": 20, "control.periods": 30,
                                       "control.output_stride": 1, **extra})
    run = simulate_controlled(exact(cfg), controller, metrics=False)
    h = 1 / cfg.road.frequency / cfg.solver.steps_per_period
    k = np.round(run.t / h).astype(int)
    assert np.array_equal(k, np.arange(k.size))
    Y = _libcosim_run(_export(tmp_path, cfg, controller), _step_ns(cfg), int(k[-1]))
    assert _rel(Y, run.y[:, :8]) <= 1e-12
    force = np.max(np.abs(run.output("u_f")))
    assert force > 1.0  # the law did act
    if "control.force_limit" in extra:  # and saturated
        assert force == pytest.approx(150.0, rel=1e-12)
