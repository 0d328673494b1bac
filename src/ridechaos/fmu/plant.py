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
    [perturb]      # robustness --plant: the FMU parameter of each configuration key it scales (optional)
    "vehicle.mb" = "body.mass"

Without a mapping the names are ridechaos's own (an FMU written by ``ridechaos fmu export``), and the FMU's
parameters that are configuration keys get the configuration's values, so ``--config`` and ``--set`` reach the
plant as they reach ridechaos's own car.

The run's outputs (deflections, tire and stop forces, body acceleration: :data:`CL_OUTPUT_NAMES`) are ridechaos's
model evaluated at the plant's sampled states, with the forces the law applied there; they are the plant's own for
ridechaos's FMU and a model estimate for any other.  They feed the same metrics as the internal loop
(:func:`ridechaos.metrics.control_metrics`): settling time, power, stroboscopic convergence.

:func:`robustness_plant` is the robustness study (``ridechaos robustness --plant``) on the FMU: the controller
designed on the nominal configuration, the plant's parameters scaled in the FMU, and the outputs from ridechaos's
model of the same perturbed car (the configuration's keys scaled by the same factors).
"""

from __future__ import annotations

import math
import shutil
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Config, ConfigError

__all__ = ["PlantMap", "PlantRun", "read_plant_map", "robustness_plant", "simulate_plant"]

STATE_NAMES = ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r")


@dataclass(frozen=True)
class PlantMap:
    """The FMU variables of the car's states and actuator inputs, and parameter start values."""

    states: tuple = STATE_NAMES
    inputs: tuple = ("u_f", "u_r")
    parameters: dict = field(default_factory=dict)
    #: configuration key -> FMU parameter, for robustness --plant (None: ridechaos's own names)
    perturb: dict | None = None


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
        raise ConfigError("--plant-map: [parameters] must be a table of name = value")
    perturb = doc.get("perturb", {})
    if not isinstance(perturb, dict) or not all(isinstance(v, str) for v in perturb.values()):
        raise ConfigError('--plant-map: [perturb] must be a table of "configuration.key" = "FMU parameter"')
    from ..control.robustness import PERTURBED_KEYS

    unknown = sorted(set(perturb) - set(PERTURBED_KEYS))
    if unknown:
        raise ConfigError(f"--plant-map: [perturb] {unknown[0]!r} is not a key the robustness study scales "
                          f"({', '.join(PERTURBED_KEYS[:3])}, ...)")
    return PlantMap(tuple(str(st[k]) for k in STATE_NAMES), (str(inp["u_f"]), str(inp["u_r"])), dict(params),
                    dict(perturb))


@dataclass
class PlantRun:
    """A controlled run of an external plant: times ``t`` (m,) [s], states ``y`` (m, 8), applied forces ``u``
    (m, 2) [N] and the loop's output channels ``outputs`` (m, :data:`CL_OUTPUT_NAMES`) at the communication
    points, the switch-on time ``t_on`` [s], the forcing period ``T`` and delay ``tau`` [s], and the metrics of
    :func:`ridechaos.metrics.control_metrics`."""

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
    outputs: np.ndarray | None = None
    tau: float = math.nan
    start: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)

    @property
    def status(self):
        from ..integrate.rk import RunStatus

        return RunStatus(0 if self.success else 1, int(max(self.t.size - 1, 0)),
                         float(self.t[-1]) if self.t.size else 0.0, message=self.message)

    def _stride(self) -> int:
        return max(1, round(self.T / (self.t[1] - self.t[0]))) if self.t.size > 1 else 1

    @property
    def strobe_t(self) -> np.ndarray:
        return self.t[::self._stride()]

    @property
    def strobe_y(self) -> np.ndarray:
        return self.y[::self._stride()]

    def output(self, name: str) -> np.ndarray:
        from ..control.common import CL_OUTPUT_NAMES

        return self.outputs[:, CL_OUTPUT_NAMES.index(name)]

    def summary(self) -> dict:
        last = self.t >= self.t[-1] - self.T - 1e-12
        sy = self.strobe_y
        return {"controller": self.controller, "plant_fmu": self.fmu, "success": self.success,
                "message": self.message, "t_on_s": self.t_on, "steps": int(self.t.size - 1),
                "last_period_max_abs": {n: float(np.max(np.abs(self.y[last, i]))) for i, n in enumerate(STATE_NAMES)},
                "last_period_max_force_n": [float(np.max(np.abs(self.u[last, j]))) for j in range(2)],
                "strobe_last_change": float(np.max(np.abs(sy[-1] - sy[-2]))) if sy.shape[0] > 1 else math.nan,
                "plant_start_values": self.start, "metrics": self.metrics}

    def to_dataset(self):
        import json

        import xarray as xr

        from ..io import finite_json
        from ..control.common import CL_OUTPUT_NAMES, CL_OUTPUT_UNITS

        data = {n: ("time", self.y[:, i]) for i, n in enumerate(STATE_NAMES)}
        if self.outputs is not None:
            for j, (n, unit) in enumerate(zip(CL_OUTPUT_NAMES, CL_OUTPUT_UNITS)):
                data[n] = ("time", self.outputs[:, j], {"units": unit, "source": "ridechaos's model at the plant's "
                                                        "sampled states, with the forces applied there"})
        data["u_f"], data["u_r"] = ("time", self.u[:, 0], {"units": "N"}), ("time", self.u[:, 1], {"units": "N"})
        return xr.Dataset(data, coords={"time": ("time", self.t, {"units": "s"})},
                          attrs={"controller": self.controller, "plant_fmu": self.fmu, "t_on_s": self.t_on,
                                 "forcing_period_s": self.T, "success": int(self.success), "message": self.message,
                                 "loop": "sampled: the law at the communication points, held over each step",
                                 "plant_start_values_json": json.dumps(self.start, default=float),
                                 "metrics_json": json.dumps(finite_json(self.metrics))})


def _variables(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def _is_own(md) -> bool:
    """Whether the FMU is one ``ridechaos fmu export`` wrote (its parameters are configuration keys)."""
    return md.coSimulation is not None and md.coSimulation.modelIdentifier == "ridechaos_halfcar"


def _own_start_values(config: Config, variables: dict) -> dict:
    """ridechaos's FMU: its model parameters from ``config`` (the FMI-typed values the export would write)."""
    from .export import MODEL_KEYS, fmu_parameters

    return {p["name"]: p["start"] for p in fmu_parameters(config)
            if p["name"] in MODEL_KEYS and p["name"] in variables}


def _base_values(config: Config, md, variables: dict, mapping: PlantMap, own_names: bool) -> dict:
    """The FMU's start values before a case's own: the configuration's for ridechaos's FMU named as its own, then
    the mapping's [parameters]."""
    return (_own_start_values(config, variables) if own_names and _is_own(md) else {}) | mapping.parameters


def _read_fmu(fmu_path, mapping: PlantMap):
    """(path, model description, its variables by name); ConfigError for a file that is not a fitting FMU."""
    from fmpy import read_model_description

    path = Path(fmu_path)
    if not path.exists():
        raise ConfigError(f"--plant: {path} does not exist")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # any reader error: not an FMU
        raise ConfigError(f"--plant: {path} is not an FMU ({type(exc).__name__}: {exc})") from None
    if md.coSimulation is None:
        raise ConfigError(f"--plant: {path} has no co-simulation interface")
    if md.coSimulation.modelIdentifier == "ridechaos_fullcar":
        raise ConfigError(f"--plant: {path} is ridechaos's full car; the plant loop drives a half car (8 states)")
    if _is_own(md) and not (md.modelName or "").endswith("(passive)"):
        raise ConfigError(f"--plant: {path} carries its own controller ({md.modelName}), which overrides u_f and "
                          f"u_r; export the passive FMU as the plant")
    variables = _variables(md)
    own = mapping == PlantMap()
    for name in (*mapping.states, *mapping.inputs, *mapping.parameters):
        if name not in variables:
            raise ConfigError(f"--plant: the FMU has no variable {name!r} (without --plant-map the names are "
                              f"ridechaos's own)" if own else f"--plant-map: the FMU has no variable {name!r}")
    return path, md, variables


def simulate_plant(config: Config, controller: str, fmu_path, mapping: PlantMap | None = None, *,
                   on_periods: int | None = None, periods: int | None = None, start: dict | None = None,
                   metrics: bool = True, plant: Config | None = None) -> PlantRun:
    """Run ``controller``'s law, designed on ``config``, on the FMU ``fmu_path`` (module docstring):
    ``control.on_periods`` uncontrolled, then ``control.periods`` controlled.  ``start``: more FMU start values
    (name -> value) over the mapping's; ``plant``: ridechaos's model of the FMU's car for the output channels and
    the history's slopes (default ``config``; :func:`robustness_plant` gives each case's perturbed car).
    ConfigError for an FMU or mapping that does not fit, a controller with states of its own or a per-period
    input, or a non-periodic road."""
    from fmpy import extract, instantiate_fmu
    from fmpy.simulation import apply_start_values

    from ..control import plugin
    from ..control.closedloop import closed_loop
    from ..control.common import CL_OUTPUT_NAMES, N_CL_OUTPUTS
    from ..control.history import hist_push, history_start

    own_names = mapping is None
    mapping = mapping or PlantMap()
    path, md, variables = _read_fmu(fmu_path, mapping)
    for name in start or {}:
        if name not in variables:
            raise ConfigError(f"--plant: the FMU has no parameter {name!r}")
    loop = closed_loop(config, controller, plant=plant)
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
    values = _base_values(config, md, variables, mapping, own_names) | (start or {})
    fmi3 = md.fmiVersion.startswith("3")
    unzipped = None
    try:
        unzipped = extract(str(path))
        fmu = instantiate_fmu(unzipped, md, fmi_type="CoSimulation")
    except Exception as exc:  # no binary for this platform, a library that does not load: one line
        if unzipped is not None:
            shutil.rmtree(unzipped, ignore_errors=True)
        raise ConfigError(f"--plant: {path} cannot be loaded here ({type(exc).__name__}: {exc})") from None
    get = fmu.getFloat64 if fmi3 else fmu.getReal
    set_ = fmu.setFloat64 if fmi3 else fmu.setReal
    t_arr = np.arange(total + 1) * h
    Y = np.full((total + 1, 8), np.nan)
    U = np.zeros((total + 1, 2))
    O = np.full((total + 1, N_CL_OUTPUTS), np.nan)
    i_u = [CL_OUTPUT_NAMES.index("u_f"), CL_OUTPUT_NAMES.index("u_r")]
    ok, message = True, "completed"
    try:
        if fmi3:
            apply_start_values(fmu, md, values)
            fmu.enterInitializationMode(startTime=0.0)
        else:
            fmu.setupExperiment(startTime=0.0)
            apply_start_values(fmu, md, values)
            fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        y = np.array(get(vr_states), dtype=float)
        history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
        for k in range(total):
            t = k * h
            if k == n_on:
                loop.switch_on(t, y)
            Y[k] = y
            O[k] = loop.outputs(t, y)  # the law and the actuator at (t, y), the car's derived quantities
            U[k] = O[k, i_u]  # the applied (saturated) forces
            set_(vr_inputs, [float(O[k, i_u[0]]), float(O[k, i_u[1]])])
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            y = np.array(get(vr_states), dtype=float)
            if not math.isfinite(y.sum()):
                ok, message = False, f"the plant's states became non-finite at t = {t + h:.6g} s"
                break
            # the history: the plant's state at the step's end, with ridechaos's model slope for the Hermite
            hist_push(loop.H, t + h, y, loop.derivative(t + h, y))
        else:
            Y[total] = y
            O[total] = loop.outputs(total * h, y)
            U[total] = O[total, i_u]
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
    run = PlantRun(config, loop.controller, str(path), t_arr[:last], Y[:last], U[:last], n_on * h, T, ok, message,
                   O[:last], loop.tau, {k: v for k, v in values.items()})
    if metrics:
        from ..metrics import control_metrics

        run.metrics = control_metrics(run, nominal=loop.nominal)
    return run


def _fmu_value(md_var, values: dict) -> float:
    """A Real parameter's nominal value: the start value the run sets, or the FMU's own."""
    if md_var.name in values:
        return float(values[md_var.name])
    if md_var.start is None:
        raise ConfigError(f"--plant: the FMU's parameter {md_var.name!r} has no start value to scale")
    return float(md_var.start)


def robustness_plant(config: Config, controller: str, fmu_path, mapping: PlantMap | None = None, *,
                     samples: int | None = None, spread: float | None = None, seed: int | None = None,
                     mass_factor: float | None = None, progress=None):
    """The robustness study on an external plant (``ridechaos robustness --plant``): ``controller`` designed on
    the nominal ``config`` drives the FMU with its parameters as given (nominal), with the body mass and pitch
    inertia parameters times ``robustness.mass_factor``, and with ``samples`` Monte Carlo plants, whose factors
    are those of :func:`ridechaos.control.robustness.robustness` (the same seed draws the same factors) applied to
    the FMU parameters the mapping's ``[perturb]`` names (ridechaos's FMU: its own).  A :class:`RobustnessResult`
    whose ``perturbed`` lists the keys scaled; the full car's track phases do not apply (the FMU is the plant)."""
    from ..control.robustness import (PERTURBED_KEYS, RobustnessResult, _verdict, mass_perturbed, random_plants,
                                      study_settings)

    samples, spread, seed, mass_factor = study_settings(config, samples, spread, seed, mass_factor)
    own_names = mapping is None
    mapping = mapping or PlantMap()
    path, md, variables = _read_fmu(fmu_path, mapping)
    if mapping.perturb is not None:
        perturb = dict(mapping.perturb)
    elif own_names and _is_own(md):
        perturb = {k: k for k in PERTURBED_KEYS if k in variables}
    else:
        perturb = {}
    for key, name in perturb.items():
        v = variables.get(name)
        if v is None or v.causality != "parameter" or v.type not in ("Real", "Float64"):
            raise ConfigError(f"--plant-map: [perturb] {key} = {name!r} is not a real parameter of the FMU")
    twice = sorted({n for n in perturb.values() if list(perturb.values()).count(n) > 1})
    if twice:
        raise ConfigError(f"--plant-map: [perturb] names the FMU parameter {twice[0]!r} for two keys")
    for key in ("vehicle.mb", "vehicle.J"):
        if key not in perturb:
            raise ConfigError(f"--plant-map: [perturb] names no FMU parameter for {key} (the mass test scales it)")
    base = _base_values(config, md, variables, mapping, own_names)
    nominal = {name: _fmu_value(variables[name], base) for name in perturb.values()}
    factors, models = random_plants(config, samples, spread, seed, keys=perturb)  # unscaled keys: factor 1
    # each case: the FMU's start values, and ridechaos's model of that car (its outputs, the history's slopes)
    cases = [({}, config), ({perturb[k]: nominal[perturb[k]] * mass_factor for k in ("vehicle.mb", "vehicle.J")},
                            mass_perturbed(config, mass_factor))]
    for row, model in zip(factors, models):
        cases.append(({perturb[k]: nominal[perturb[k]] * f for k, f in zip(PERTURBED_KEYS, row) if k in perturb},
                      model))
    out, metrics = [], []
    for i, (start, model) in enumerate(cases):
        run = simulate_plant(config, controller, path, None if own_names else mapping, start=start, plant=model)
        out.append(_verdict(run, None) | {"plant_start_values": start})
        metrics.append(run.metrics)
        if progress is not None:
            progress(i + 1, len(cases))
    return RobustnessResult(controller, out[0], out[1], mass_factor, out[2:], factors, spread, seed, metrics[0],
                            metrics[1], [], plant=str(path), perturbed=[k for k in PERTURBED_KEYS if k in perturb])
