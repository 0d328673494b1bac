"""simulate(): result shape, stroboscopic samples, streaming statistics, failure flags, NetCDF output."""

import numpy as np
import pytest
import xarray as xr

import ridechaos as rc
from ridechaos.io import write_netcdf

CUBIC = {"nonlinear.kf2_cubic": 1e6, "nonlinear.kr2_cubic": 1e6, "nonlinear.tire_contact": "bilateral"}


def test_result_shapes_and_strobe(cfg):
    c = cfg.replace(CUBIC)
    run = rc.simulate(c, periods=20)
    spp = c.solver.steps_per_period
    assert run.success and run.status.steps == 20 * spp
    assert run.states.shape == (20 * spp + 1, 8) and run.outputs.shape == (20 * spp + 1, 12)
    T = 1 / c.road.frequency
    np.testing.assert_allclose(run.strobe_time, T * np.arange(21), rtol=0, atol=1e-12)
    # strobe samples are the trajectory at t = kT (exact grid hits)
    np.testing.assert_array_equal(run.strobe_states, run.states[::spp])
    # outputs: the road channels are the road itself
    road = rc.make_road(c).evaluate(run.time)
    np.testing.assert_allclose(run.outputs[:, 0], road[:, 0], atol=1e-15)


def test_streaming_statistics_equal_trajectory_statistics(cfg):
    c = cfg.replace(CUBIC)
    run = rc.simulate(c, periods=40)
    w0, w1 = run.window
    sel = (run.time > w0 + 1e-12) & (run.time <= w1 + 1e-12)
    for i, name in enumerate(run.state_names):
        assert run.max_abs[name] == pytest.approx(np.max(np.abs(run.states[sel, i])), rel=1e-15)
        assert run.rms[name] == pytest.approx(np.sqrt(np.mean(run.states[sel, i] ** 2)), rel=1e-9)
    lean = rc.simulate(c, periods=40, keep_trajectory=False)
    assert lean.states.shape == (0, 8)  # O(1) memory: nothing but reductions and strobe samples kept
    assert lean.max_abs == run.max_abs
    np.testing.assert_array_equal(lean.strobe_states, run.strobe_states)


def test_strobe_phase_and_stride(cfg):
    run = rc.simulate(cfg, periods=10, strobe_phase=np.pi, output_stride=4)
    T = 1 / cfg.road.frequency
    np.testing.assert_allclose(run.strobe_time, T * (0.5 + np.arange(10)), atol=1e-12)
    assert run.time.size == 10 * cfg.solver.steps_per_period // 4 + 1


def test_adaptive_agrees_with_rk4(cfg):
    c = cfg.replace(CUBIC)
    a = rc.simulate(c, periods=20)
    b = rc.simulate(c.replace({"solver.method": "dopri5", "solver.rtol": 1e-10, "solver.atol": 1e-12}), periods=20)
    assert b.success and b.time.shape == a.time.shape
    # trajectory on the same grid via dense output; RK4 at h = T/400 is accurate to ~1e-8 here
    np.testing.assert_allclose(b.states, a.states, rtol=0, atol=1e-6 * np.abs(a.states).max())


def test_divergence_is_flagged_not_silent(cfg):
    run = rc.simulate(cfg.replace({"solver.divergence_bound": 0.01}), periods=5)
    assert not run.success
    assert "diverged" in run.message and "t =" in run.message
    assert np.all(np.isfinite(run.states))
    assert run.summary()["success"] is False


def test_adaptive_reports_a_nonfinite_state(cfg):
    c = cfg.replace({"solver.method": "dopri5", "nonlinear.kf2_cubic": 1e300, "solver.divergence_bound": 1e300})
    run = rc.simulate(c, periods=2, y0=np.array([1e5, 0, 0, 0, 0, 0, 0, 0]))  # K3 X^3 overflows to inf
    assert not run.success and "non-finite" in run.message
    tiny = rc.simulate(c, periods=2, y0=np.array([0.5, 0, 0, 0, 0, 0, 0, 0]))  # finite but ~1e297 m/s^2
    assert not tiny.success and "step size" in tiny.message


def test_absurd_sizes_are_refused(cfg):
    with pytest.raises(rc.ConfigError, match="exceed"):
        rc.simulate(cfg, duration=1e300)
    with pytest.raises(rc.ConfigError, match="GiB"):
        rc.simulate(cfg, periods=10_000_000)
    lean = rc.simulate(cfg, periods=10, keep_trajectory=False)  # reductions only: no size limit but the steps
    assert lean.success


def test_run_length_errors(cfg):
    with pytest.raises(rc.ConfigError, match="exactly one"):
        rc.simulate(cfg)
    with pytest.raises(rc.ConfigError, match="not periodic"):
        rc.simulate(cfg.replace({"road.kind": "bump"}), periods=3)
    with pytest.raises(rc.ConfigError, match="must be > 0"):
        rc.simulate(cfg, periods=-1)


def test_netcdf_output(tmp_path, cfg):
    run = rc.simulate(cfg.replace({"nonlinear.tire_contact": "unilateral"}), periods=5)
    path = write_netcdf(run.to_dataset(), tmp_path / "run.nc", command_line=["ridechaos", "simulate"])
    ds = xr.open_dataset(path, engine="h5netcdf")
    for name in ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r", "road_f", "road_r", "u_f", "u_r",
                 "tire_force_f", "tire_force_r", "suspension_deflection_f", "suspension_deflection_r"):
        assert name in ds and ds[name].dims == ("time",) and "units" in ds[name].attrs
    assert ds["time"].attrs["units"] == "s" and ds["theta"].attrs["units"] == "rad"
    assert rc.config.Config(rc.load_config(None).as_dict()) is not None
    assert "[vehicle]" in ds.attrs["config_toml"] and ds.attrs["ridechaos_version"] == rc.__version__
    assert ds.attrs["command_line"] == "ridechaos simulate"
    np.testing.assert_array_equal(ds["x_b"].values, run.states[:, 0])
    assert not list(tmp_path.glob(".*.part"))  # atomic write leaves no temporary file
    ds.close()


def test_run_in_pieces_equals_one_call(cfg):
    """The fixed-step kernel continued by step index (step0) is bit-identical to one call."""
    from ridechaos.integrate.observers import Recorder
    from ridechaos.integrate.rk import integrate_fixed
    from ridechaos.integrate.tableau import RK4
    from ridechaos.models.halfcar import HalfCar

    model = HalfCar.from_config(cfg)
    h = model.road.period / 400
    runs = []
    for pieces in ([4000], [1, 999, 1234, 1766]):
        rec = Recorder(n_states=8, n_monitor=8, traj_t0=0.0, traj_dt=h, traj_count=4001)
        y = np.zeros(8)
        done = 0
        for n in pieces:
            st = integrate_fixed(model.system, rec.state, RK4, y, 0.0, h, n, step0=done)
            assert st.code == 0 and st.steps == n
            done += n
        assert st.t_end == 4000 * h
        runs.append((y.copy(), rec.fp.copy()))
    assert runs[0][0].tobytes() == runs[1][0].tobytes()
    assert runs[0][1].tobytes() == runs[1][1].tobytes()


@pytest.mark.parametrize("kernel", ["exact", "fast"])
def test_interrupted_run_resumes_from_its_checkpoint(cfg, tmp_path, monkeypatch, kernel):
    """simulate(checkpoint=...) interrupted between pieces (a KeyboardInterrupt after the third piece) leaves
    its checkpoint; the rerun continues from it and equals the uninterrupted run bit for bit; the checkpoint
    is removed at the end, and a checkpoint of other inputs is not used.  Both single-trajectory kernels (the
    fast one carries the last stage in the checkpoint)."""
    import ridechaos.simulation as sim

    cfg = cfg.replace({"solver.trajectory": kernel})
    ck = tmp_path / "ck.npz"
    ref = rc.simulate(cfg, periods=120, output_stride=7)
    name = "integrate_fixed" if kernel == "exact" else "integrate_registers"
    real = getattr(sim, name)
    calls = {"n": 0, "step0": []}

    def interrupting(*args, step0=0, **kw):
        calls["n"] += 1
        calls["step0"].append(step0)
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(*args, step0=step0, **kw)

    monkeypatch.setattr(sim, name, interrupting)
    monkeypatch.setattr(sim, "PIECE_SECONDS", 1e-12)  # pieces of PIECE_MIN_STEPS
    monkeypatch.setattr(sim._time, "monotonic", lambda c=[0.0]: c.__setitem__(0, c[0] + 10.0) or c[0])
    with pytest.raises(KeyboardInterrupt):
        rc.simulate(cfg, periods=120, output_stride=7, checkpoint=str(ck))
    assert ck.exists()
    calls["n"], calls["step0"] = -100, []
    # a run of other inputs does not take this checkpoint
    other_ck = tmp_path / "other.npz"
    other_ck.write_bytes(ck.read_bytes())
    other = rc.simulate(cfg, periods=120, output_stride=8, checkpoint=str(other_ck))
    assert calls["step0"][0] == 0 and other.success and not other_ck.exists()
    calls["step0"] = []
    res = rc.simulate(cfg, periods=120, output_stride=7, checkpoint=str(ck))
    assert calls["step0"][0] > 0 and res.resumed_at_step == calls["step0"][0]  # resumed, not restarted
    assert not ck.exists()
    for a, b in ((res.time, ref.time), (res.states, ref.states), (res.outputs, ref.outputs),
                 (res.strobe_states, ref.strobe_states)):
        assert a.tobytes() == b.tobytes()
    assert res.max_abs == ref.max_abs and res.rms == ref.rms and res.status == ref.status
