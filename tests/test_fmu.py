"""The exported FMU (fmu/export.py, fmu/c/ridechaos_halfcar.c) the way FMI users check one: fmpy's validation,
fmpy's simulation against `ridechaos simulate` and the closed loop, several communication steps, and a loop of
instantiate/reset/free under a memory check.  The C file is the model's one C form: these runs are the test
that it does not drift from the compiled kernel."""

import shutil
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

import ridechaos as rc

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")

STATES = ["x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r"]


def exact(cfg):
    """The configuration on the exact single-trajectory kernel: the FMU's C is bit for bit with it (the
    default ``solver.trajectory = "fast"`` rounds otherwise, tests/test_registers.py)."""
    return cfg.replace({"solver.trajectory": "exact"})


def _export(tmp_path, cfg, controller="passive", name="car.fmu", fmi="2", model="halfcar"):
    from ridechaos.fmu.export import export_fmu

    return str(export_fmu(cfg, tmp_path / name, controller=controller, fmi=fmi, model=model))


def test_fmu_validates_and_declares_every_model_key(tmp_path):
    """fmpy.validate_fmu finds no problem; every configuration key the model reads is a parameter with the
    configuration's value, unit and description; the sources and a CMakeLists.txt are inside."""
    from ridechaos.config import SCHEMA
    from ridechaos.fmu.export import MODEL_KEYS

    cfg = rc.default_config().replace({"vehicle.mb": 1250.0})
    path = _export(tmp_path, cfg)
    assert validate_fmu(path) == []
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        md = ET.fromstring(z.read("modelDescription.xml"))
    assert {"sources/ridechaos_halfcar.c", "sources/rc_params.h", "sources/CMakeLists.txt",
            "binaries/linux64/ridechaos_halfcar.so"} <= names
    params = {v.get("name"): v for v in md.iter("ScalarVariable") if v.get("causality") == "parameter"}
    keys = {k.dotted: k for k in SCHEMA}
    for key in MODEL_KEYS:
        v = params[key]
        assert v.get("description") == keys[key].doc
        typ = v[0]
        if typ.tag == "Real":
            assert float(typ.get("start")) == float(cfg[key])
            assert (typ.get("unit") is not None) == (keys[key].unit not in ("", "-"))
    assert float(params["vehicle.mb"][0].get("start")) == 1250.0


@pytest.mark.parametrize("f, extra", [(2.5, {}), (4.2, {}), (3.9, {"stops.enabled": True, "road.amplitude": 0.1}),
                                      (4.2, {"nonlinear.tire_contact": "bilateral", "vehicle.mb": 1274.4})])
def test_passive_fmu_equals_simulate(tmp_path, f, extra):
    """fmpy's simulation of the passive FMU on its built-in sine road, one communication step per RK4 step, 50
    periods: the states of `ridechaos simulate` to 1e-12 relative (measured: bit for bit, the chaotic 4.2 Hz
    run, the stops and the bilateral tire included)."""
    cfg = rc.default_config().replace({"road.frequency": f, **extra})
    T, spp = 1 / f, cfg.solver.steps_per_period
    res = fmpy.simulate_fmu(_export(tmp_path, cfg), stop_time=50 * T, output_interval=T / spp, output=STATES)
    run = rc.simulate(exact(cfg), periods=50)
    Y = np.column_stack([res[k] for k in STATES])
    assert Y.shape == run.states.shape and np.array_equal(res["time"], run.time)
    scale = np.max(np.abs(run.states), axis=0)
    assert np.max(np.abs(Y - run.states) / scale) <= 1e-12


@pytest.mark.parametrize("controller, extra", [
    ("skyhook", {}), ("skyhook", {"control.force_limit": 300.0}), ("skyhook", {"control.on_phase": 1.0,
                                                                               "road.frequency": 3.0}),
    ("groundhook", {"control.groundhook_blend": 0.3}), ("pyragas", {}), ("pyragas", {"control.force_limit": 300.0}),
    ("pyragas", {"control.pyragas_signals": "suspension"})])
def test_controlled_fmu_equals_the_closed_loop(tmp_path, controller, extra):
    """Each controller's FMU (the law inside, switched on at control.t_on; Pyragas with its delay ring and the
    Hermite read) against `simulate_controlled` at 4.2 Hz, where the uncontrolled car is chaotic: 20 periods off,
    30 on, saturated or not, switched on mid-period: the states to 1e-12 relative.  Measured: bit for bit but for
    Pyragas on body signals (2e-15: its gain matrix G^-1 diag(k) is inverted in closed form in C, by LAPACK in
    Python)."""
    from ridechaos.control.closedloop import simulate_controlled

    cfg = rc.default_config().replace({"road.frequency": 4.2, "control.on_periods": 20, "control.periods": 30,
                                       **extra})
    h = 1 / cfg.road.frequency / cfg.solver.steps_per_period
    run = simulate_controlled(exact(cfg), controller, metrics=False)
    res = fmpy.simulate_fmu(_export(tmp_path, cfg, controller), stop_time=run.t[-1], output_interval=h,
                            output=STATES + ["actuator_force_f"])
    Y = np.column_stack([res[k] for k in STATES])[np.round(run.t / h).astype(int)]
    assert np.max(np.abs(Y - run.y[:, :8]) / np.max(np.abs(run.y[:, :8]), axis=0)) <= 1e-12
    if "control.force_limit" in extra:  # saturated: never beyond the limit (skyhook reaches it at the switch-on)
        assert np.max(np.abs(res["actuator_force_f"])) <= 300.0 * (1 + 1e-12)
        if controller == "skyhook":
            assert np.max(np.abs(res["actuator_force_f"])) == pytest.approx(300.0, rel=1e-12)


def test_road_inputs_converge_with_the_communication_step(tmp_path):
    """road.builtin = false: the road comes in as inputs, held over each communication step.  Fed with the
    sine road sampled at 4, 2 and 1 RK4 steps, 10 periods at 2.5 Hz: the distance to the built-in road's run
    halves with the step (first order: the hold), and at one step it is within 1 % of max |x_b|; and the
    built-in road gives the same states whatever the communication step (whole multiples of h)."""
    cfg = rc.default_config()
    f, spp = cfg.road.frequency, cfg.solver.steps_per_period
    T, h = 1 / f, 1 / f / spp
    path = _export(tmp_path, cfg)
    ref = fmpy.simulate_fmu(path, stop_time=10 * T, output_interval=h, output=STATES)
    for m in (5, 40):
        coarse = fmpy.simulate_fmu(path, stop_time=10 * T, output_interval=m * h, output=["x_b"])
        assert np.array_equal(coarse["x_b"], ref["x_b"][::m])
    t = np.arange(0, 10 * T + 5 * h, h / 4)
    w, A, a = 2 * np.pi * f, cfg.road.amplitude, cfg.road.phase
    sig = np.zeros(t.size, dtype=[("time", float), ("road_f", float), ("road_r", float), ("road_rate_f", float),
                                  ("road_rate_r", float)])
    sig["time"], sig["road_f"], sig["road_r"] = t, A * np.sin(w * t), A * np.sin(w * t + a)
    sig["road_rate_f"], sig["road_rate_r"] = A * w * np.cos(w * t), A * w * np.cos(w * t + a)
    errs = []
    for m in (4, 2, 1):
        r = fmpy.simulate_fmu(path, stop_time=10 * T, output_interval=m * h, input=sig, output=["x_b"],
                              start_values={"road.builtin": False})
        errs.append(np.max(np.abs(r["x_b"] - ref["x_b"][::m])))
    scale = np.max(np.abs(ref["x_b"]))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.01 * scale, errs
    assert 1.5 < errs[0] / errs[1] < 2.6 and 1.5 < errs[1] / errs[2] < 2.6, errs


@pytest.mark.parametrize("controller, model", [("passive", "halfcar"), ("pyragas", "halfcar"),
                                               ("passive", "fullcar")])
def test_instantiate_reset_free_leaks_no_memory(tmp_path, controller, model):
    """1000 rounds of instantiate, initialise, 10 steps, reset, initialise again, free (the Pyragas FMU allocates
    and frees its delay ring each time; the full car's FMU, which allocates no ring, the same loop): the heap in
    use (glibc's mallinfo2) grows by less than 0.5 MiB (a leak of the ~1.1 kB instance shows as ~1.1 MiB: checked
    by building the FMU with fmi2FreeInstance not freeing)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = _export(tmp_path, rc.default_config().replace({"control.on_periods": 0}), controller,
                   model=model)  # pyragas: its ring
    md = read_model_description(path)
    unzipped = extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="car")

    import ctypes

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                    "fsmblks", "uordblks", "fordblks", "keepcost")]

    libc = ctypes.CDLL(None)
    if not hasattr(libc, "mallinfo2"):
        pytest.skip("no glibc mallinfo2")
    libc.mallinfo2.restype = MallInfo2

    def rss():  # the bytes malloc has handed out and not had back (the process's heap in use)
        return libc.mallinfo2().uordblks + libc.mallinfo2().hblkhd

    def one_round():
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for i in range(10):
            fmu.doStep(currentCommunicationPoint=i * 1e-3, communicationStepSize=1e-3)
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)  # fmpy's freeInstance would also unload the library

    for _ in range(50):
        one_round()
    before = rss()
    for _ in range(1000):
        one_round()
    assert rss() - before < 2**19
    fmu.freeLibrary()
    shutil.rmtree(unzipped, ignore_errors=True)


def test_cli_fmu_export(tmp_path, capsys):
    from ridechaos.cli import main

    assert main(["fmu", "export", "--set", "road.frequency=4.2", "--out", str(tmp_path / "c.fmu"), "-q"]) == 0
    assert validate_fmu(str(tmp_path / "c.fmu")) == []
    assert main(["fmu", "export", "--out", str(tmp_path / "c.zip")]) == 2
    assert main(["fmu", "export", "--controller", "sliding-delayed", "--out", str(tmp_path / "p.fmu")]) == 2
    assert main(["fmu", "export", "--fmi", "4", "--out", str(tmp_path / "p.fmu")]) == 2
    assert main(["fmu", "export", "--set", "road.kind=bump", "--out", str(tmp_path / "p.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and "--out" in err[0] and "--controller" in err[1] and "--fmi" in err[2]
    assert "road.kind" in err[3]


def test_pyragas_fmu_needs_whole_internal_steps(tmp_path):
    """The delay ring is on the step grid: a communication step that is not a whole number of internal steps is
    refused (fmi2Error); whole multiples run."""
    cfg = rc.default_config().replace({"road.frequency": 4.2, "control.on_periods": 1, "control.periods": 2})
    path = _export(tmp_path, cfg, "pyragas")
    h = 1 / 4.2 / 400
    ok = fmpy.simulate_fmu(path, stop_time=2 / 4.2, output_interval=4 * h, output=["x_b"])
    assert np.all(np.isfinite(ok["x_b"]))
    with pytest.raises(Exception, match="fmi2DoStep failed"):
        fmpy.simulate_fmu(path, stop_time=2 / 4.2, output_interval=2.5 * h, output=["x_b"])


@pytest.mark.parametrize("controller", ["passive", "pyragas"])
def test_fmi3_fmu_validates_and_equals_ridechaos(tmp_path, controller):
    """The FMI 3.0 FMU (the same C, FMI 3.0's functions; the ones it does not offer generated as stubs that
    return an error): fmpy's validation finds no problem, and its run at 4.2 Hz equals `ridechaos simulate`
    (passive) or the closed loop (Pyragas, 20 periods off, 30 on) to 1e-12 relative."""
    from ridechaos.control.closedloop import simulate_controlled

    cfg = rc.default_config().replace({"road.frequency": 4.2, "control.on_periods": 20, "control.periods": 30})
    path = _export(tmp_path, cfg, controller, fmi="3")
    assert validate_fmu(path) == []
    with zipfile.ZipFile(path) as z:
        assert "binaries/x86_64-linux/ridechaos_halfcar.so" in z.namelist()
        assert ET.fromstring(z.read("modelDescription.xml")).get("fmiVersion") == "3.0"
    h = 1 / 4.2 / cfg.solver.steps_per_period
    if controller == "passive":
        run = rc.simulate(exact(cfg), periods=50)
        t, y = run.time, run.states
    else:
        run = simulate_controlled(exact(cfg), controller, metrics=False)
        t, y = run.t, run.y[:, :8]
    res = fmpy.simulate_fmu(path, stop_time=t[-1], output_interval=h, output=STATES)
    Y = np.column_stack([res[k] for k in STATES])[np.round(t / h).astype(int)]
    assert np.max(np.abs(Y - y) / np.max(np.abs(y), axis=0)) <= 1e-12


def test_pyragas_fmu_with_road_inputs_equals_the_passive_one_before_its_switch_on(tmp_path):
    """Road inputs change between steps: the Pyragas FMU must not reuse a step-end derivative computed with the
    old input.  With the controller never switched on, it equals the passive FMU fed the same inputs, bit for
    bit (it drifted by 4e-5 m before the fix)."""
    cfg = rc.default_config().replace({"control.on_periods": 10**6})
    h = 1 / cfg.road.frequency / cfg.solver.steps_per_period
    t = np.arange(0, 4000 * h + 5 * h, h)
    sig = np.zeros(t.size, dtype=[("time", float), ("road_f", float), ("road_r", float)])
    sig["time"], sig["road_f"], sig["road_r"] = t, 0.05 * np.sin(7 * t), 0.05 * np.sin(7 * t + 0.4)
    runs = [fmpy.simulate_fmu(_export(tmp_path, cfg, ctl, name=f"{ctl}.fmu"), stop_time=4000 * h, output_interval=h,
                              input=sig, output=["x_b"], start_values={"road.builtin": False})["x_b"]
            for ctl in ("passive", "pyragas")]
    assert np.array_equal(runs[0], runs[1]) and np.max(np.abs(runs[0])) > 1e-3


def test_a_failed_build_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    """A compiler that fails: `fmu export` says so in one line and exits 1 (the input was valid)."""
    from ridechaos.cli import main

    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "gcc").write_text("#!/bin/sh\necho 'gcc: fatal error: no input files' >&2\nexit 1\n")
    (fake / "gcc").chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake}:/usr/bin:/bin")
    assert main(["fmu", "export", "--out", str(tmp_path / "c.fmu")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "building the FMU" in err[0] and not (tmp_path / "c.fmu").exists()


@pytest.mark.skipif(shutil.which("cmake") is None, reason="no cmake")
@pytest.mark.parametrize("model, fmi", [("halfcar", "2"), ("fullcar", "3")])
def test_the_fmus_sources_build_with_their_cmake(tmp_path, model, fmi):
    """What a Windows or macOS user does: build the binary from the FMU's own sources/ with its CMakeLists.txt
    (cmake's default flags, not the exporter's), put it in the FMU, and run it: the same states as the FMU as
    exported, to 1e-12 of their range (measured: bit for bit, both built without FMA contraction), for the half
    car (FMI 2.0, 4.2 Hz, chaotic) and the full car (FMI 3.0, with the generated FMI 3.0 stubs)."""
    import subprocess

    from fmpy import read_model_description

    cfg = rc.default_config().replace({"road.frequency": 4.2, "fullcar.track_phase": 0.5})
    path = _export(tmp_path, cfg, fmi=fmi, model=model)
    md = read_model_description(path)
    ident = md.coSimulation.modelIdentifier
    root = tmp_path / "unzipped"
    with zipfile.ZipFile(path) as z:
        z.extractall(root)
    for cmd in (["cmake", "-S", str(root / "sources"), "-B", str(tmp_path / "build")],
                ["cmake", "--build", str(tmp_path / "build")]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    built = next((tmp_path / "build").rglob(f"{ident}.so"))
    (so,) = list((root / "binaries").rglob(f"{ident}.so"))
    shutil.copy(built, so)
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(root).as_posix())
    names = ["x_b", "theta", "v_b"] + (["phi", "x_fl", "v_rr"] if model == "fullcar" else ["x_f", "v_r"])
    h = 1.0 / (4.2 * cfg.solver.steps_per_period)
    a = fmpy.simulate_fmu(path, stop_time=4000 * h, output_interval=h, output=names)
    b = fmpy.simulate_fmu(str(rebuilt), stop_time=4000 * h, output_interval=h, output=names)
    for n in names:
        assert np.all(np.abs(b[n] - a[n]) <= 1e-12 * np.abs(a[n]).max()), n
