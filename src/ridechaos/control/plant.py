"""External plants: a co-simulation FMU (an exported CarSim, Adams, Modelica or ridechaos vehicle) with
ridechaos's controllers in the loop, through fmpy (``ridechaos control --plant car.fmu``).

At every communication point t_k = k h (h the loop's step, ``1 / (road.frequency solver.steps_per_period)`` on
the sine road) the car's eight states are read from the FMU's variables the mapping names, the controller's
compiled law gives the actuator forces there (its delay history is the FMU's own past states, stored at the
communication points; its slopes, used only between them, come from ridechaos's model), the forces are set on
the FMU's inputs and held over the step (zero-order hold), and the FMU is stepped by h.

This is a sampled-data loop, slower than the compiled one (about 10-30 us a step through fmpy) and not the same
loop: the law acts on the sampled states, held over each step, where ridechaos's loop evaluates it at every RK4
stage.  The two differ by O(h) during transients; on a T-periodic orbit a non-invasive law's force vanishes in
both, so both hold the same orbit (tests/test_plant.py).  It is for validation against an external model, not
for maps.

The mapping (TOML) names the FMU's variables:

    [states]       # the car's states, in SI units, from the static equilibrium
    x_b = "x_b"    # ... theta, x_f, x_r, v_b, omega, v_f, v_r
    [inputs]
    u_f = "u_f"    # actuator forces [N] between body and wheel (tension of the spring positive)
    u_r = "u_r"
    [parameters]   # start values set before initialisation (optional)
    "road.frequency" = 4.2

Without a mapping the names are ridechaos's own (an FMU written by ``ridechaos fmu export``).
"""

from __future__ import annotations

import math
import shutil
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Config, ConfigError

__all__ = ["PlantMap", "PlantRun", "read_plant_map", "simulate_plant"]

STATE_NAMES = ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r")


@dataclass(frozen=True)
class PlantMap:
    """The FMU variables of the car's states and actuator inputs, and parameter start values."""

    states: tuple = STATE_NAMES
    inputs: tuple = ("u_f", "u_r")
    parameters: dict = field(default_factory=dict)


def read_plant_map(path) -> PlantMap:
    """The mapping file (module docstring); ConfigError naming what is missing or wrong."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"--plant-map: {p} does not exist")
    try:
        doc = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--plant-map: {p} is not TOML ({exc})") from None
    st, inp = doc.get("states", {}), doc.get("inputs", {})
    missing = [k for k in STATE_NAMES if k not in st] + [k for k in ("u_f", "u_r") if k not in inp]
    if missing:
        raise ConfigError(f"--plant-map: {p} names no FMU variable for {', '.join(missing)}")
    params = doc.get("parameters", {})
    if not isinstance(params, dict):
        raise ConfigError(f"--plant-map: [parameters] must be a table of name = value")
    return PlantMap(tuple(str(st[k]) for k in STATE_NAMES), (str(inp["u_f"]), str(inp["u_r"])), dict(params))


@dataclass
class PlantRun:
    """A controlled run of an external plant: times ``t`` (m,) [s], states ``y`` (m, 8), applied forces ``u``
    (m, 2) [N] at the communication points, the switch-on time ``t_on`` [s] and the stroboscopic samples."""

    config: Config
    controller: str
    fmu: str
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    t_on: float
    T: float
    success: bool
    message: str

    @property
    def strobe_y(self) -> np.ndarray:
        n = max(1, round(self.T / (self.t[1] - self.t[0]))) if self.t.size > 1 else 1
        return self.y[::n]

    def summary(self) -> dict:
        last = self.t >= self.t[-1] - self.T - 1e-12
        sy = self.strobe_y
        return {"controller": self.controller, "plant_fmu": self.fmu, "success": self.success,
                "message": self.message, "t_on_s": self.t_on, "steps": int(self.t.size - 1),
                "last_period_max_abs": {n: float(np.max(np.abs(self.y[last, i]))) for i, n in enumerate(STATE_NAMES)},
                "last_period_max_force_n": [float(np.max(np.abs(self.u[last, j]))) for j in range(2)],
                "strobe_last_change": float(np.max(np.abs(sy[-1] - sy[-2]))) if sy.shape[0] > 1 else math.nan}

    def to_dataset(self):
        import xarray as xr

        data = {n: ("time", self.y[:, i]) for i, n in enumerate(STATE_NAMES)}
        data["u_f"], data["u_r"] = ("time", self.u[:, 0], {"units": "N"}), ("time", self.u[:, 1], {"units": "N"})
        return xr.Dataset(data, coords={"time": ("time", self.t, {"units": "s"})},
                          attrs={"controller": self.controller, "plant_fmu": self.fmu, "t_on_s": self.t_on,
                                 "forcing_period_s": self.T, "success": int(self.success), "message": self.message,
                                 "loop": "sampled: the law at the communication points, held over each step"})


def _variables(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def simulate_plant(config: Config, controller: str, fmu_path, mapping: PlantMap | None = None, *,
                   on_periods: int | None = None, periods: int | None = None) -> PlantRun:
    """Run ``controller``'s law on the FMU ``fmu_path`` (module docstring): ``control.on_periods`` uncontrolled,
    then ``control.periods`` controlled.  ConfigError for an FMU or mapping that does not fit, a controller with
    states of its own or a per-period input, or a non-periodic road."""
    from fmpy import extract, instantiate_fmu, read_model_description
    from fmpy.simulation import apply_start_values

    from . import plugin
    from .closedloop import closed_loop
    from .common import W_U
    from .history import hist_push, history_start

    mapping = mapping or PlantMap()
    path = Path(fmu_path)
    if not path.exists():
        raise ConfigError(f"--plant: {path} does not exist")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # any reader error: not an FMU
        raise ConfigError(f"--plant: {path} is not an FMU ({type(exc).__name__}: {exc})") from None
    if md.coSimulation is None:
        raise ConfigError(f"--plant: {path} has no co-simulation interface")
    variables = _variables(md)
    for name in (*mapping.states, *mapping.inputs, *mapping.parameters):
        if name not in variables:
            raise ConfigError(f"--plant-map: the FMU has no variable {name!r}")
    loop = closed_loop(config, controller)
    decl = plugin.get(loop.controller).decl
    if loop.n != 8 or "per_period" in decl.hooks:
        raise ConfigError(f"--controller {loop.controller}: an external plant takes laws without states of their "
                          f"own or per-period inputs (pyragas, skyhook, groundhook, lqr, ...)")
    if loop.model.road.period is None:
        raise ConfigError("road.kind: the plant's loop runs on a periodic road")
    c = config.control
    on_periods = c.on_periods if on_periods is None else int(on_periods)
    periods = c.periods if periods is None else int(periods)
    h, T = loop.h, loop.T
    spp = round(T / h)
    n_on = on_periods * spp + int(round(c.on_phase / (2 * math.pi) * spp)) % spp
    total = n_on + periods * spp
    vr_states = [variables[n].valueReference for n in mapping.states]
    vr_inputs = [variables[n].valueReference for n in mapping.inputs]
    fmi3 = md.fmiVersion.startswith("3")
    unzipped = extract(str(path))
    fmu = instantiate_fmu(unzipped, md, fmi_type="CoSimulation")
    get = fmu.getFloat64 if fmi3 else fmu.getReal
    set_ = fmu.setFloat64 if fmi3 else fmu.setReal
    t_arr = np.arange(total + 1) * h
    Y = np.full((total + 1, 8), np.nan)
    U = np.zeros((total + 1, 2))
    ok, message = True, "completed"
    try:
        if fmi3:
            apply_start_values(fmu, md, mapping.parameters)
            fmu.enterInitializationMode(startTime=0.0)
        else:
            fmu.setupExperiment(startTime=0.0)
            apply_start_values(fmu, md, mapping.parameters)
            fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        y = np.array(get(vr_states), dtype=float)
        history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
        for k in range(total):
            t = k * h
            if k == n_on:
                loop.switch_on(t, y)
            Y[k] = y
            loop.derivative(t, y)  # the law and the actuator at (t, y): the applied forces in w[W_U:W_U+2]
            u = loop.system.w[W_U:W_U + 2].copy()
            U[k] = u
            set_(vr_inputs, list(map(float, u)))
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            y = np.array(get(vr_states), dtype=float)
            if not np.all(np.isfinite(y)):
                ok, message = False, f"the plant's states became non-finite at t = {t + h:.6g} s"
                break
            # the history: the plant's state at the step's end, with ridechaos's model slope for the Hermite
            hist_push(loop.H, t + h, y, loop.derivative(t + h, y))
        else:
            Y[total] = y
            loop.derivative(total * h, y)
            U[total] = loop.system.w[W_U:W_U + 2]
    except Exception as exc:  # an FMU call that failed: the run is flagged, not a traceback
        ok, message = False, f"the plant FMU failed: {type(exc).__name__}: {exc}"
    finally:
        try:
            fmu.terminate()
            fmu.freeInstance()
        except Exception:  # a failed FMU may refuse to terminate: it is freed with the process
            pass
        shutil.rmtree(unzipped, ignore_errors=True)
    last = int(np.flatnonzero(np.isfinite(Y[:, 0]))[-1]) + 1 if np.isfinite(Y[:, 0]).any() else 0
    return PlantRun(config, loop.controller, str(path), t_arr[:last], Y[:last], U[:last], n_on * h, T, ok, message)
