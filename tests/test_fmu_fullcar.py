"""The full car's FMU (``ridechaos fmu export --model fullcar``: models/fullcar.py in the FMU's C file under
RC_FULLCAR) checked as test_fmu.py checks the half car's: fmpy's validation, fmpy's simulation against the compiled
kernel (``integrate_fixed`` of ``FullCar.system``) on runs that roll, lift off and touch the stops, the corner
forces and the road as inputs, communication steps of 1 and 5 RK4 steps, the outputs against the model's corner
laws, and libcosim as a second importer."""

import math
import platform
import shutil

import numpy as np
import pytest

import ridechaos as rc

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

from ridechaos.fmu.export import FULLCAR_KEYS, FULLCAR_OUTPUTS, FULLCAR_STATES  # noqa: E402
from ridechaos.integrate.observers import Recorder  # noqa: E402
from ridechaos.integrate.rk import integrate_fixed  # noqa: E402
from ridechaos.integrate.tableau import RK4  # noqa: E402
from ridechaos.models import halfcar as hc  # noqa: E402
from ridechaos.models.fullcar import FullCar, _corner  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")

STATES = [n for n, _, _ in FULLCAR_STATES]
CORNERS = ("fl", "fr", "rl", "rr")


def _export(tmp_path, cfg, fmi="2", name="full.fmu"):
    from ridechaos.fmu.export import export_fmu

    return str(export_fmu(cfg, tmp_path / name, model="fullcar", fmi=fmi))


def _kernel(cfg, periods, u=None):
    """The compiled kernel's full car from rest: times and states at every RK4 step."""
    car = FullCar.from_config(cfg)
    spp = cfg.solver.steps_per_period
    h = car.road.period / spp
    n = int(periods * spp)
    rec = Recorder(n_states=14, traj_t0=0.0, traj_dt=h, traj_count=n + 1)
    assert integrate_fixed(car.system(u), rec.state, RK4, np.zeros(14), 0.0, h, n).success
    t, y = rec.trajectory()[:2]
    return car, h, n, t, y


def _fmpy(path, h, n, every=1, start=None, inputs=None, output=STATES):
    res = fmpy.simulate_fmu(path, stop_time=n * h, output_interval=every * h, start_values=start or {},
                            input=inputs, output=output)
    return res["time"], np.column_stack([res[o] for o in output])


def test_fullcar_fmu_validates_and_declares_its_variables(tmp_path):
    """fmpy.validate_fmu finds no problem in the FMI 2.0 and 3.0 FMUs; every model key of the full car (the half
    car's without the controller's, and the [fullcar] keys) is a parameter, with the 14 states' start values,
    the 12 inputs (road and force at each corner) and the outputs."""
    from fmpy import read_model_description

    cfg = rc.default_config()
    for fmi in ("2", "3"):
        path = _export(tmp_path, cfg, fmi, f"full{fmi}.fmu")
        assert validate_fmu(path) == []
        md = read_model_description(path)
        assert md.coSimulation.modelIdentifier == "ridechaos_fullcar"
        by = {v.name: v for v in md.modelVariables}
        params = {n for n, v in by.items() if v.causality == "parameter"}
        assert set(FULLCAR_KEYS) <= params and not any(n.startswith("control.") for n in params)
        assert {f"start.{n}" for n in STATES} <= params
        assert [n for n, v in by.items() if v.causality == "input"] == (
            [f"road_{c}" for c in CORNERS] + [f"road_rate_{c}" for c in CORNERS] + [f"u_{c}" for c in CORNERS])
        assert [n for n, v in by.items() if v.causality == "output"] == [n for n, _, _ in FULLCAR_OUTPUTS]
        assert float(by["fullcar.roll_inertia"].start) == cfg.fullcar.roll_inertia


@pytest.mark.parametrize("extra", [
    {},  # 2.5 Hz, symmetric tracks: no roll
    {"road.frequency": 4.2, "fullcar.track_phase": 0.5, "stops.enabled": True},  # chaotic, rolling, on its stops
    {"road.frequency": 3.9, "fullcar.track_phase": 1.5, "road.amplitude": 0.12, "fullcar.roll_inertia": 380.0},
])
def test_fullcar_fmu_equals_the_kernel(tmp_path, extra):
    """fmpy's run of the full car's FMU (FMI 2.0 and 3.0, one communication step per RK4 step) against the
    compiled kernel over 20 periods: equal to 1e-12 of each state's range (measured: bit for bit, the C written
    in fullcar.py's operation order and built without FMA contraction).  The cases do what they are for: the
    phased ones roll, the 4.2 Hz one passes a stop clearance, the 0.12 m one lifts wheels off."""
    cfg = rc.default_config().replace(extra)
    car, h, n, t, y = _kernel(cfg, 20)
    scale = np.abs(y).max(axis=0) + 1e-300
    if cfg.fullcar.track_phase:
        assert scale[2] > 1e-3  # it rolls
    extra_out = [f"suspension_deflection_{c}" for c in CORNERS] + [f"tire_force_{c}" for c in CORNERS]
    for fmi in ("2", "3"):
        tf, out = _fmpy(_export(tmp_path, cfg, fmi, f"c{fmi}.fmu"), h, n, output=STATES + extra_out)
        yf = out[:, :14]
        assert tf.shape == t.shape and np.array_equal(tf, t)
        assert np.all(np.abs(yf - y) <= 1e-12 * scale), np.abs(yf - y).max(axis=0)
    defl, tire = out[:, 14:18], out[:, 18:22]
    if cfg.stops.enabled:  # beyond the jounce or rebound clearance at some corner
        assert (defl.min() < -cfg.stops.jounce_clearance) or (defl.max() > cfg.stops.rebound_clearance)
    if cfg.road.amplitude > 0.1:
        assert (tire.min(axis=0) == 0.0).sum() >= 2  # wheels leave the ground


def test_fullcar_fmu_inputs_and_communication_steps(tmp_path):
    """The corner forces and the road as inputs: a flat road given as zero road inputs (road.builtin false) and
    constant corner forces (300, -200, 150, 50) N equal the kernel's run with those forces on a road of zero
    amplitude, bit for bit; the sine road run at communication steps of 5 RK4 steps equals the 1-step run at the
    common points (the FMU steps on ridechaos's grid: equal, not only convergent)."""
    u = np.array([300.0, -200.0, 150.0, 50.0])
    cfg = rc.default_config().replace({"road.amplitude": 0.0})
    car, h, n, t, y = _kernel(cfg, 6, u)
    assert np.abs(y[:, 2]).max() > 1e-4  # the unequal forces roll the body
    path = _export(tmp_path, rc.default_config())
    inputs = np.array([(0.0, *([0.0] * 8), *u), (n * h, *([0.0] * 8), *u)],
                      dtype=[("time", float)] + [(f"road_{c}", float) for c in CORNERS]
                      + [(f"road_rate_{c}", float) for c in CORNERS] + [(f"u_{c}", float) for c in CORNERS])
    tf, yf = _fmpy(path, h, n, start={"road.builtin": False}, inputs=inputs)
    assert np.array_equal(yf, y)
    cfg = rc.default_config().replace({"fullcar.track_phase": 0.5})
    path = _export(tmp_path, cfg, name="phase.fmu")
    car, h, n, t, y = _kernel(cfg, 10)
    _, y1 = _fmpy(path, h, n)
    t5, y5 = _fmpy(path, h, n, every=5)
    assert np.array_equal(y5, y1[::5]) and np.array_equal(y1, y)


def test_fullcar_fmu_outputs_are_the_models_corner_laws(tmp_path):
    """The outputs at each communication point against the model evaluated at the FMU's own states: the corner
    deflections (X - X_s of fullcar.py), the tire forces (its N, 0 while a wheel is off the ground: the 4.2 Hz
    run with A = 0.12 m lifts three wheels off), the body heave acceleration (the kernel's derivative) and the
    road at the corners (the left track the sine, the right shifted by track_phase); to 1e-12 of each channel's
    range (measured: equal, but the deflections within 5e-16: the FMU forms them without the static offset
    that X - X_s adds and takes away)."""
    cfg = rc.default_config().replace({"road.frequency": 4.2, "fullcar.track_phase": 0.5, "road.amplitude": 0.12})
    car = FullCar.from_config(cfg)
    spp = cfg.solver.steps_per_period
    h, n = car.road.period / spp, 10 * spp
    names = [n_ for n_, _, _ in FULLCAR_OUTPUTS]
    tf, out = _fmpy(_export(tmp_path, cfg), h, n, output=names)
    col = {nm: out[:, j] for j, nm in enumerate(names)}
    y = np.column_stack([col[s] for s in STATES])
    p, shift = car.p, cfg.fullcar.track_phase / (2 * np.pi) * car.road.period
    left, right = car.road.evaluate(tf), car.road.evaluate(tf - shift)
    want = {nm: np.empty(tf.size) for nm in names
            if nm.startswith(("suspension_deflection_", "tire_force_", "road_out_", "body_acceleration"))}
    for i in range(tf.size):
        for c, (fr_idx, is_left) in enumerate(((0, True), (0, False), (1, True), (1, False))):
            rd = left[i] if is_left else right[i]
            trig = math.sin(y[i, 1]), math.cos(y[i, 1]), math.sin(y[i, 2]), math.cos(y[i, 2])
            F, N, l, sb, X, V = _corner(p, y[i], fr_idx, is_left, rd[fr_idx], rd[2 + fr_idx], *trig)
            xs = p[hc.P_XSF if fr_idx == 0 else hc.P_XSR]
            want[f"suspension_deflection_{CORNERS[c]}"][i] = X - xs
            want[f"tire_force_{CORNERS[c]}"][i] = N
            want[f"road_out_{CORNERS[c]}"][i] = rd[fr_idx]
        want["body_acceleration"][i] = car.derivative(y[i], tf[i])[7]
    assert sum(col[f"tire_force_{c}"].min() == 0.0 for c in CORNERS) == 3  # three wheels leave the ground
    for nm in want:
        scale = np.abs(want[nm]).max() + 1e-300
        assert np.all(np.abs(col[nm] - want[nm]) <= 1e-12 * scale), (nm, np.abs(col[nm] - want[nm]).max())
    for c in CORNERS:
        assert np.all(col[f"actuator_force_{c}"] == 0.0)


@pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                    reason="libcosimpy has wheels for Linux x86_64 only")
def test_fullcar_fmu_under_libcosim(tmp_path):
    """A second importer: libcosim (tests/test_fmu_libcosim.py) runs the full car's FMU at 4.0 Hz (a 625 us
    step, a whole number of nanoseconds) with a left/right phase, and gives the kernel's states to 1e-12
    (measured: bit for bit)."""
    pytest.importorskip("libcosimpy")
    from .test_fmu_libcosim import _libcosim_run, _rel

    cfg = rc.default_config().replace({"road.frequency": 4.0, "fullcar.track_phase": 0.5})
    car, h, n, t, y = _kernel(cfg, 5)
    got = _libcosim_run(_export(tmp_path, cfg), 625_000, n, outputs=STATES)
    assert _rel(got, y) <= 1e-12  # libcosimpy's reader drops the last sample: _rel compares the rest


def test_cli_fullcar_export(tmp_path, capsys):
    """`ridechaos fmu export --model fullcar` writes a valid FMU; a controller with the full car, or an unknown
    model, is one line and exit 2."""
    from ridechaos.cli import main

    assert main(["fmu", "export", "--model", "fullcar", "--set", "fullcar.track_phase=0.5", "--out",
                 str(tmp_path / "f.fmu"), "-q"]) == 0
    assert validate_fmu(str(tmp_path / "f.fmu")) == []
    assert main(["fmu", "export", "--model", "fullcar", "--controller", "pyragas", "--out",
                 str(tmp_path / "p.fmu")]) == 2
    assert main(["fmu", "export", "--model", "bus", "--out", str(tmp_path / "p.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--controller" in err[0] and "--model" in err[1]
