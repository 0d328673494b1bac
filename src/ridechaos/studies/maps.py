"""Parameter maps in the plane of two config keys: batched ensembles per chunk, a resumable Zarr store.

The grid (y, x) is cut into chunks; each chunk is one :func:`ridechaos.analysis.ensemble.ensemble` call
(all cores) and one region write of the store (``xarray.Dataset.to_zarr(region=...)``), its ``done``
flags written with its values.  Rerunning with the same store computes only the chunks not done; as
every member is deterministic, an interrupted and resumed map equals an uninterrupted one value for value.
The store records the configuration digest, the axes and the quantities, and refuses to resume a
different map, or one that other code computed (``code_digest``, ``ensemble_kernel``, ``numba_version``)
unless told to mix.

Quantities: ``max_abs_x_b`` [m], ``max_abs_theta`` [rad] (over the last quarter of the run), ``lle``
[1/s] (the largest Lyapunov exponent, two-trajectory method, over ``periods`` more periods with the twin),
``period`` (stroboscopic period 1-8, 0 when none), ``converging`` (1 when that period is the one the
samples converge to without having settled yet, a slow transient: :func:`ridechaos.analysis.classify.converging_period`;
0 otherwise), ``regime`` (the code of
:data:`ridechaos.analysis.classify.LABELS`: the stroboscopic samples after the transient, classified by
period, then by the exponent when ``lle`` is mapped (chaotic above +:data:`LLE_RESOLUTION` unless the 0-1 test
says regular, K <= 0.5: then ``unresolved``, classify.py rule 4), else by the 0-1 test; ``non-physical`` beyond
the [validity] limits (:func:`ridechaos.validity.check`), ``diverged`` for failed runs); ``dynamics`` (the
same code for the motion regardless of its validity: what a ``non-physical`` point would be), ``validity``
(the flags as bits, :func:`ridechaos.validity.flag_bits`; 0: valid), ``max_stop_force_f``/``_r`` [N] (the
larger of the jounce and rebound stop forces), ``stop_fraction_f``/``_r`` (the time on either stop) and
``liftoff_fraction_f``/``_r`` (the time with the tire off the road), all over the last quarter.

With a controller (``controller=NAME``) every point runs ``transient`` periods uncontrolled, switches the
controller on and runs ``periods`` more (:func:`ridechaos.control.ensemble.controlled_ensemble`); the
regime and amplitudes are then those of the controlled motion (its second half), and three more
quantities exist: ``control_success`` (1 when the run completed and its stroboscopic samples converged to
one point, the ``strobe_converged`` criterion of ``ridechaos control``), ``force_rms_f`` and
``force_rms_r`` [N] (the actuator forces over the last quarter).  A controller designed per point (the
target orbit of ``sliding`` and ``ogy``, OGY's linearised map) may have no design at a point: that point is not
run, its regime ``no-design``, its amplitudes NaN and its success 0; the other points run as without it.

With ``model="fullcar"`` the points are the passive 7-DOF full car (:mod:`ridechaos.models.fullcar`): the
quantities are the same, the validity flags and the stop and lift-off quantities of an axle from its worse
corner (:func:`ridechaos.models.fullcar.axle_view`), and one more exists: ``max_abs_phi`` [rad], the roll.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import registry, validity
from ..config import Config, ConfigError, SCHEMA
from ..io import CODE_DIGEST, provenance
from ..analysis.classify import LABELS, classify_samples
from ..analysis.ensemble import ensemble
from ..analysis.orbits import RunFailed
from ..control.ensemble import controlled_ensemble
from ..errors import DesignError
from ..integrate.rk import STATUS_NO_DESIGN

__all__ = ["QUANTITIES", "MapAxis", "parse_axis", "parameter_map"]

QUANTITIES = ("max_abs_x_b", "max_abs_theta", "period", "converging", "regime", "dynamics", "validity", "lle",
              "max_stop_force_f", "max_stop_force_r", "stop_fraction_f", "stop_fraction_r", "liftoff_fraction_f",
              "liftoff_fraction_r", "control_success", "force_rms_f", "force_rms_r", "a_w", "vdv", "dlc_f", "dlc_r",
              "travel_rms_f", "travel_rms_r", "max_abs_phi")
CONTROL_ONLY = ("control_success", "force_rms_f", "force_rms_r")
#: Ride quantities -> their key of ridechaos.metrics.ride_metrics: one run of ``ride.duration`` seconds of the
#: configured road per point (any road kind), the figures over (``ride.transient``, ``ride.duration``)
RIDE = {"a_w": "a_w_seat_m_s2", "vdv": "vdv_seat_m_s1_75", "dlc_f": "dlc_front", "dlc_r": "dlc_rear",
        "travel_rms_f": "travel_rms_front_m", "travel_rms_r": "travel_rms_rear_m"}
_INT = ("period", "converging", "regime", "dynamics", "validity", "control_success")
_UNITS = {"lle": "1/s", "max_abs_theta": "rad", "max_abs_phi": "rad", "max_abs_x_b": "m", "force_rms_f": "N",
          "force_rms_r": "N", "max_stop_force_f": "N", "max_stop_force_r": "N", "stop_fraction_f": "1",
          "stop_fraction_r": "1",
          "liftoff_fraction_f": "1", "liftoff_fraction_r": "1", "a_w": "m/s^2", "vdv": "m/s^1.75", "dlc_f": "1",
          "dlc_r": "1", "travel_rms_f": "m", "travel_rms_r": "m"}
_KEYS = {k.dotted: k for k in SCHEMA}
#: half-width [1/s] of the band put around a mapped exponent for the regime: a finite-time estimate over
#: the map's periods is not resolved better than this, so |lle| below it counts as zero (quasi-periodic)
LLE_RESOLUTION = 0.05


@dataclass(frozen=True)
class MapAxis:
    key: str
    values: np.ndarray

    @property
    def units(self) -> str:
        return _KEYS[self.key].unit


def parse_axis(text: str, what: str) -> MapAxis:
    """``section.key=START:STOP:COUNT`` (or ``section.key=v1,v2,...``) as an axis."""
    key, sep, rng = text.partition("=")
    key = key.strip()
    if not sep or key not in _KEYS or _KEYS[key].kind is not float:
        raise ConfigError(f"{what}: expected section.key=START:STOP:COUNT with a numeric config key, got {text!r}")
    if ":" in rng:
        return MapAxis(key, parse_range(rng, what, max_count=10**7))
    try:
        vals = np.array([float(v) for v in rng.split(",")])
    except ValueError:
        raise ConfigError(f"{what}: expected START:STOP:COUNT or a comma list, got {rng!r}") from None
    if not np.all(np.isfinite(vals)):
        raise ConfigError(f"{what}: the values must be finite, got {rng!r}")
    check_range_text(rng, vals, what)
    return MapAxis(key, vals)


def check_range_text(text: str, vals: np.ndarray, what: str) -> None:
    """Refuse a degenerate range: START:STOP:1 with START != STOP (which end is meant?), START:START:COUNT
    with COUNT > 1 (one point repeated), and repeated values in a list."""
    if ":" in text:
        a, b, n = text.split(":")
        a, b, n = float(a), float(b), int(n)
        if n == 1 and a != b:
            raise ConfigError(f"{what}: {text!r} has one point for two different ends; give COUNT >= 2, or "
                              f"START:START:1 for one value")
        if n > 1 and a == b:
            raise ConfigError(f"{what}: {text!r} is an empty range (START = STOP) repeated {n} times; give two "
                              f"different ends")
    if np.unique(vals).size != vals.size:
        raise ConfigError(f"{what}: {text!r} repeats a value")


def point_quantities(config: Config, res, transient: int) -> dict[str, np.ndarray]:
    """Every map quantity per member of an (optionally controlled) ensemble result (module docstring)."""
    n = len(res.updates)
    controlled = hasattr(res, "converged")
    names, max_abs, nonpositive = res.names, res.max_abs, res.nonpositive
    fullcar = getattr(res, "model", "halfcar") == "fullcar"
    if fullcar:  # the full car's corners as the half car's axles
        from ..models.fullcar import axle_view

        names, max_abs, nonpositive = axle_view(names, max_abs, nonpositive)
    n_states = 14 if fullcar else 8  # the car's (a controlled result's samples hold the controller's after them)
    out = {"max_abs_x_b": max_abs[:, 0].copy(), "max_abs_theta": max_abs[:, 1].copy(),
           "period": np.zeros(n, dtype=np.int8), "converging": np.zeros(n, dtype=np.int8),
           "regime": np.zeros(n, dtype=np.int8),
           "lle": res.lle.copy() if getattr(res, "lle", None) is not None else np.full(n, np.nan)}
    if fullcar:
        out["max_abs_phi"] = max_abs[:, 2].copy()
    if controlled:
        out["control_success"] = (res.converged & (res.codes == 0)).astype(np.int8)
        out["force_rms_f"] = res.rms[:, names.index("u_f")].copy()
        out["force_rms_r"] = res.rms[:, names.index("u_r")].copy()
        first = res.on_periods + res.periods // 2  # the controlled motion's second half
    else:
        first = transient
    idx = {nm: k for k, nm in enumerate(names)}
    n_st = len(names) - (nonpositive.shape[1] if nonpositive is not None else 0)

    def frac(name, i, on):  # fraction of the window with output `name` > 0 (on) or <= 0 (off)
        if nonpositive is None:
            return math.nan
        f = nonpositive[i, idx[name] - n_st]
        return 1.0 - f if on else f

    for q in ("max_stop_force_f", "max_stop_force_r", "stop_fraction_f", "stop_fraction_r", "liftoff_fraction_f",
              "liftoff_fraction_r"):
        out[q] = np.full(n, np.nan)
    out["dynamics"] = np.zeros(n, dtype=np.int8)
    out["validity"] = np.zeros(n, dtype=np.int8)
    limits = {}
    for i in range(n):
        if res.codes[i] != 0:
            lab = "no-design" if res.codes[i] == STATUS_NO_DESIGN else "diverged"
            out["regime"][i] = out["dynamics"][i] = LABELS.index(lab)
            for q in ("max_abs_x_b", "max_abs_theta", "max_abs_phi", "force_rms_f", "force_rms_r"):
                if q in out:
                    out[q][i] = math.nan
            continue
        for a in ("f", "r"):
            out[f"max_stop_force_{a}"][i] = max(max_abs[i, idx[f"jounce_stop_force_{a}"]],
                                               max_abs[i, idx[f"rebound_stop_force_{a}"]])
            out[f"stop_fraction_{a}"][i] = frac(f"jounce_stop_force_{a}", i, True) + \
                frac(f"rebound_stop_force_{a}", i, True)
            out[f"liftoff_fraction_{a}"][i] = frac(f"tire_force_{a}", i, False)
        key = tuple(sorted(res.updates[i].items()))
        if key not in limits:
            limits[key] = validity.Limits.from_config(config.replace(res.updates[i]))
        flags = validity.check(limits[key], dict(zip(names, max_abs[i])),
                               {"front": out["liftoff_fraction_f"][i], "rear": out["liftoff_fraction_r"][i]})
        out["validity"][i] = validity.flag_bits(flags)
        s = res.strobe[i, first:]
        lam = out["lle"][i]
        band = (lam - LLE_RESOLUTION, lam + LLE_RESOLUTION) if np.isfinite(lam) else None
        try:  # against the motion's amplitude, not the samples'; with the exponent when it was mapped
            c = classify_samples(s, scale=max_abs[i, :n_states], lyapunov_band=band, zero_one_if_needed=True)
            out["period"][i] = c.period
            out["converging"][i] = int(c.converging)
            out["dynamics"][i] = LABELS.index(c.label)
        except ConfigError:
            out["dynamics"][i] = LABELS.index("unresolved")
        out["regime"][i] = LABELS.index("non-physical") if flags else out["dynamics"][i]
    return out


def ride_quantities(config: Config, updates: list[dict], controller: str | None = None, *, transient: int = 100,
                    periods: int = 100, workers: int | None = None) -> dict[str, np.ndarray]:
    """The ride quantities (:data:`RIDE`) of each point: one run of ``ride.duration`` s of the configured road,
    the figures over (``ride.transient``, ``ride.duration``) (:meth:`ridechaos.simulation.SimulationResult.ride`);
    with a controller, the closed loop switched on after ``transient`` periods (or ``control.tau`` units on a
    road without a period) and run ``periods`` more, the figures over the second half of the controlled
    stretch (the body heave acceleration for a_w, the seat being the centre of mass there).  NaN where the run
    failed or the figures are undefined.  The points run on ``workers`` threads (default numba's thread
    count): the same figures for any count."""
    from ..control.common import in_threads
    from ..simulation import simulate

    if controller is not None:
        from ..control import plugin

        plugin.get(controller)  # loaded once here, not by the threads at once
    out = {q: np.full(len(updates), np.nan) for q in RIDE}
    r = config.ride

    def point(u):
        cfg = config.replace(u)
        if cfg.road.kind == "iso8608":
            cfg = cfg.replace({"road.length": max(cfg.road.length, cfg.road.speed * r.duration + 10.0)})
        if controller is not None:
            return _controlled_ride(cfg, controller, transient, periods)
        if registry.road(cfg.road.kind).periodic:  # RK4 on a periodic road runs whole periods
            from ..models.halfcar import HalfCar

            T = HalfCar.from_config(cfg).road.period
            n = int(math.ceil(r.duration / T))
            return simulate(cfg, periods=n, window=(min(r.transient, 0.5 * n * T), n * T)).ride() or {}
        stride = max(1, int(1.0 / (400.0 * cfg.solver.dt)))
        return simulate(cfg, duration=r.duration, output_stride=stride, window=(r.transient, r.duration)).ride() or {}

    for i, m in enumerate(in_threads(point, list(updates), workers)):  # the runs overlap (nogil kernels)
        for q, key in RIDE.items():
            v = m.get(key)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out[q][i] = float(v)
    return out


def _controlled_ride(cfg: Config, controller: str, transient: int, periods: int) -> dict:
    from ..control.closedloop import simulate_controlled
    from ..metrics import ride_metrics
    from ..models.halfcar import static_equilibrium

    try:
        run = simulate_controlled(cfg, controller, on_periods=transient, periods=periods, output_stride=1,
                                  metrics=False)
    except (DesignError, RunFailed):  # no design at this point: no figures (the regime says no-design)
        return {}
    if not run.success:
        return {}
    t = run.t
    w = (run.t_on + 0.5 * (t[-1] - run.t_on), float(t[-1]))
    st = static_equilibrium(cfg)
    try:
        m = ride_metrics(t, heave_acc=run.output("body_acceleration"), tire_force_f=run.output("tire_force_f"),
                         tire_force_r=run.output("tire_force_r"), static_tire_f=st.tire_force_f,
                         static_tire_r=st.tire_force_r, deflection_f=run.output("suspension_deflection_f"),
                         deflection_r=run.output("suspension_deflection_r"), window=w,
                         travel_available=cfg.ride.travel_available, min_load_fraction=cfg.ride.min_load_fraction)
    except ConfigError:
        return {}
    m["a_w_seat_m_s2"] = m.get("a_w_heave_m_s2")  # the closed loop's outputs know the centre of mass only
    m["vdv_seat_m_s1_75"] = m.get("vdv_heave_m_s1_75")
    return m


def _template(config, x: MapAxis, y: MapAxis, quantities, periods, transient, controller=None, command_line=None,
              model="halfcar"):
    import xarray as xr

    shape = (y.values.size, x.values.size)
    data = {}
    for q in quantities:
        if q in _INT:
            attrs = {"long_name": q}
            if q in ("regime", "dynamics"):
                attrs.update(flag_values=list(range(len(LABELS))), flag_meanings=" ".join(LABELS))
            if q == "validity":
                attrs.update(flag_masks=[1 << i for i in range(len(validity.FLAG_NAMES))],
                             flag_meanings=" ".join(validity.FLAG_NAMES),
                             comment="checked where the point ran; 0 also where it did not (regime diverged or "
                                     "no-design)")
            if q == "control_success":
                attrs.update(flag_values=[0, 1], flag_meanings="failed converged")
            if q == "converging":
                attrs.update(flag_values=[0, 1], flag_meanings="settled_or_not_periodic converging_to_the_period")
            data[q] = (("y", "x"), np.full(shape, -1, dtype=np.int8), attrs)
        else:
            data[q] = (("y", "x"), np.full(shape, np.nan),
                       {"units": _UNITS[q], "nan_meaning": "not computed yet (done = 0), the run failed "
                                                            "(regime = diverged), or not run: the controller has "
                                                            "no design there (regime = no-design)"})
    data["done"] = (("y", "x"), np.zeros(shape, dtype=np.int8), {"long_name": "point computed (1)"})
    return xr.Dataset(data, coords={"x": ("x", x.values, {"key": x.key, "units": x.units}),
                                    "y": ("y", y.values, {"key": y.key, "units": y.units})},
                      attrs={"config_digest": config.digest(), "x_key": x.key, "y_key": y.key,
                             "quantities": ",".join(quantities), "periods": periods, "transient_periods": transient,
                             "controller": controller or "none", "model": model,
                             **provenance(command_line, config),
                             **code_attrs(_kernel_description(config, controller)),
                             "config_toml": config.to_toml()})


def _kernel_description(config: Config, controller) -> str:
    """Which kernel computes the map's ensembles: the scalar reference (``exact``) or the SIMD lanes with their
    count and instruction set.  A controlled map runs in lanes when its controller has a lane law and the loop no
    actuator lag or constant history (:func:`ridechaos.control.ensemble._loop_lanes`); a road whose phase
    outgrows the lanes' sincos falls back to the reference."""
    if config.solver.ensemble != "lanes":
        return "exact"
    if controller is not None:
        from ..control import plugin

        c = config.control
        ctl = plugin.get(controller)
        accepts = getattr(ctl.module, "lane_accepts", None)
        if (ctl.lanes is None or c.actuator_bandwidth > 0 or c.history == "constant"
                or (accepts is not None and not accepts(config))):
            return "exact"
    from ..integrate.lanes import lane_width, provenance as lanes_provenance

    return lanes_provenance(lane_width())


def map_store_bytes(x: MapAxis, y: MapAxis, quantities) -> float:
    """Upper bound [bytes] of a map store's size (uncompressed values, the flags and the chunk digests)."""
    per = sum(1 if q in _INT else 8 for q in quantities) + 1
    return float(x.values.size) * y.values.size * per + (1 << 20)


def check_request(quantities, controller: str | None, periods: int, chunk: int = 1,
                  scheduler: str | None = None, *, x: MapAxis | None = None, y: MapAxis | None = None,
                  transient: int = 0, model: str = "halfcar") -> str | None:
    """Validate a map request (quantities against the controller and the model, chunk, scheduler; with the
    axes, the memory the grid and one chunk need); returns the controller (None for the passive car)."""
    from ..analysis.ensemble import MODELS

    if model not in MODELS:
        raise ConfigError(f"--model: expected one of {', '.join(MODELS)}, got {model!r}")
    if x is not None and y is not None and x.key == y.key:
        raise ConfigError("--y: the two axes must vary different keys")
    if len(set(quantities)) != len(tuple(quantities)):
        raise ConfigError(f"--quantity: {','.join(quantities)!r} names a quantity twice")
    if periods < 16 or transient < 0:
        raise ConfigError("--periods/--transient: need periods >= 16 and transient >= 0")
    if chunk < 1:
        raise ConfigError(f"--chunk: must be >= 1, got {chunk}")
    if chunk > 4096:
        raise ConfigError(f"--chunk: at most 4096 points a side, got {chunk}")
    if not (scheduler in (None, "local", "processes") or scheduler.startswith("tcp://")):
        raise ConfigError(f"--scheduler: expected local, processes or tcp://HOST:PORT, got {scheduler!r}")
    for q in quantities or ("",):
        if q not in QUANTITIES:
            raise ConfigError(f"--quantity: {q!r} is not one of {', '.join(QUANTITIES)}")
    if controller == "passive":
        controller = None
    if model == "fullcar" and controller not in (None, "passive"):
        raise ConfigError("--controller: the full-car map is of the passive car (the full car's closed loops run "
                          "in ridechaos robustness)")
    if model != "fullcar" and "max_abs_phi" in quantities:
        raise ConfigError("--quantity: max_abs_phi (the roll) needs --model fullcar")
    if model == "fullcar" and any(q in RIDE for q in quantities):
        raise ConfigError(f"--quantity: the ride quantities ({', '.join(RIDE)}) are the half car's; not with "
                          "--model fullcar")
    if controller is None and any(q in CONTROL_ONLY for q in quantities):
        raise ConfigError(f"--quantity: {', '.join(CONTROL_ONLY)} need --controller")
    if controller is not None:
        from ..control import plugin

        plugin.get(controller)  # an unknown name: its one-line error
        if "lle" in quantities:
            raise ConfigError("--quantity: lle is not mapped with a controller (the closed loop is a delay "
                              "equation; use control_success, or ridechaos control for its exponent)")
        if periods < 8:
            raise ConfigError(f"--periods: a controlled map needs >= 8 controlled periods, got {periods}")
    for axis in (x, y):
        if axis is not None and axis.key.startswith("solver."):
            raise ConfigError(f"--x/--y: {axis.key}: a map's points share one solver; set it with --set, not as "
                              "an axis")
    if x is not None and y is not None:
        from ..io import check_memory
        from ..analysis.ensemble import _check_ensemble_memory

        ny, nx = y.values.size, x.values.size
        per = sum(1 if q in _INT else 8 for q in quantities) + 1
        # the grid is held whole when the store is made and when the finished map is read back
        check_memory(float(ny) * nx * per, f"--x/--y: a grid of {ny} x {nx} points", "use fewer points per axis")
        members = min(chunk, ny) * min(chunk, nx)
        if controller is None:
            n = 14 if model == "fullcar" else 8
            _check_ensemble_memory(members, transient + periods + 1, 2 * (n + n) + 16)
        else:
            _check_ensemble_memory(members, transient + periods + 1, 2 * 20 + 8)
    return controller


def parse_quantities(text: str) -> tuple[str, ...]:
    """``regime,max_abs_x_b`` as a tuple of quantity names (checked by :func:`check_request`)."""
    return tuple(q.strip() for q in text.split(",") if q.strip())


def parse_range(text: str, what: str, max_count: int = 10**6) -> np.ndarray:
    """``START:STOP:COUNT`` (finite ends, 1 <= COUNT <= ``max_count``) as its values."""
    try:
        a, b, n = text.split(":")
        a, b, n = float(a), float(b), int(n)
    except ValueError:
        raise ConfigError(f"{what}: expected START:STOP:COUNT, got {text!r}") from None
    if not (n >= 1 and np.isfinite(a) and np.isfinite(b)) or n > max_count:
        raise ConfigError(f"{what}: expected a finite range and 1 <= COUNT <= {max_count:.0e}, got {text!r}")
    vals = np.linspace(a, b, n)
    check_range_text(text, vals, what)
    return vals


def map_summary(ds, quantities, controller: str | None, store) -> dict:
    """The JSON summary of a finished map: its shape and keys, the finished fraction, the count of each regime
    and, for a controlled map, the fraction of the grid where the controller succeeds."""
    from ..analysis.classify import LABELS

    summary = {"store": str(store), "shape": [int(ds.sizes["y"]), int(ds.sizes["x"])],
               "x_key": ds.attrs.get("x_key"), "y_key": ds.attrs.get("y_key"),
               "done_fraction": float(ds["done"].values.mean())}
    if "regime" in quantities:
        codes, counts = np.unique(ds["regime"].values, return_counts=True)
        summary["regime_counts"] = {LABELS[int(c)]: int(n) for c, n in zip(codes, counts) if c >= 0}
    if "control_success" in quantities:
        v = ds["control_success"].values
        summary["controller"] = controller
        summary["control_success_fraction"] = float((v == 1).sum() / max((v >= 0).sum(), 1))
    return summary


def parameter_map(config: Config, x: MapAxis, y: MapAxis, *, quantities=("regime", "max_abs_x_b"),
                  store: str | Path, chunk: int = 16, periods: int = 100, transient: int = 100,
                  progress=None, max_chunks: int | None = None, scheduler: str | None = None,
                  controller: str | None = None, command_line: list[str] | None = None, model: str = "halfcar",
                  mixed_code: bool = False):
    """Compute (or resume) the map into the Zarr ``store``; returns the opened dataset.  ``scheduler``:
    None / ``local`` (in-process, the ensembles use all cores), ``processes`` (a local dask.distributed
    cluster) or ``tcp://HOST:PORT`` (an existing dask.distributed scheduler; the store must be reachable from
    the workers).  ``max_chunks`` stops after that many computed chunks (an interruption, for tests).
    ``controller``: map the closed loop of that controller (module docstring); None or ``passive`` for
    the passive car.  ``model``: the half car (``halfcar``) or the passive 7-DOF full car (``fullcar``: its
    validity and stop quantities per axle from the axle's worse corner, :func:`ridechaos.models.fullcar.axle_view`).
    A store with chunks left that other code computed (its ``code_digest``, ``ensemble_kernel`` or
    ``numba_version``) is not resumed unless ``mixed_code`` (:func:`_check_same_code`).

    Faults.  One process writes a store at a time (a lock file ``.NAME.lock`` beside it names the owner; a
    second one is refused, a stale lock taken over).  Each chunk's values are written first, then its
    ``done`` flags, then ``chunk_digest`` (a SHA-256 of the chunk's values); on resume a chunk counts as done
    only when its values read back whole and match their digest, so a chunk truncated on disk or left half
    written by a killed worker is recomputed (said on stderr).  A chunk whose worker died is rescheduled by
    dask and, should dask give up, resubmitted by the map (:data:`CHUNK_ATTEMPTS`); a lost scheduler or a
    failed write stops the map with :class:`ridechaos.outputs.OutputFailed`, the chunks written kept."""
    from ..outputs import exclusive

    controller = check_request(quantities, controller, periods, chunk, scheduler, model=model)
    store = Path(store)
    with exclusive(store.parent / f".{store.name}.lock", f"the map store {store}", "--store"):
        return _parameter_map(config, x, y, tuple(quantities), store, chunk, periods, transient, progress,
                              max_chunks, scheduler, controller, command_line, model, mixed_code)


#: times a chunk is submitted before the map gives up on it (dask itself retries a task whose worker died
#: ``distributed.scheduler.allowed-failures`` times first)
CHUNK_ATTEMPTS = 3


def _chunk_digest(values: dict[str, np.ndarray]) -> int:
    """A positive int64 from the SHA-256 of a chunk's arrays (name order), 0 meaning "not written"."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(values):
        a = np.ascontiguousarray(values[name])
        if a.dtype.kind == "f":  # one NaN: the store reads every NaN back as its fill value's bit pattern
            a = np.where(np.isnan(a), np.nan, a)
        h.update(name.encode() + a.dtype.str.encode() + repr(a.shape).encode() + a.tobytes())
    return (int.from_bytes(h.digest()[:8], "little") >> 2) | 1


def _blocks(ny: int, nx: int, chunk: int):
    return [((j // chunk, i // chunk), (slice(j, min(j + chunk, ny)), slice(i, min(i + chunk, nx))))
            for j in range(0, ny, chunk) for i in range(0, nx, chunk)]


def _verified_done(store: Path, old, quantities, chunk: int) -> np.ndarray:
    """The blocks of an existing store that are whole: ``done`` set, values readable and equal to their digest
    (module docstring).  Damaged ones are reported on stderr (they will be recomputed)."""
    import sys

    ny, nx = old.sizes["y"], old.sizes["x"]
    names = list(quantities) + ["done"]
    whole: dict[str, np.ndarray | None] = {}
    for q in names:  # one read per variable; a damaged chunk makes it fail, then per block below
        try:
            whole[q] = old[q].values
        except Exception:  # noqa: BLE001 - a codec error, a short file: read block by block
            whole[q] = None
    try:
        digests = old["chunk_digest"].values
    except Exception:  # noqa: BLE001
        digests = None
    legacy = "chunk_digest" not in old.variables  # a store of an older ridechaos: its done flags decide
    done = np.zeros((ny, nx), dtype=bool)
    damaged = []
    for (cy, cx), (sy, sx) in _blocks(ny, nx, chunk):
        vals = {}
        try:
            for q in names:
                vals[q] = whole[q][sy, sx] if whole[q] is not None else old[q][sy, sx].values
            if not vals["done"].all():
                continue
            if legacy:
                done[sy, sx] = True
                continue
            stored = int(digests[cy, cx]) if digests is not None else int(old["chunk_digest"][cy, cx].values)
        except Exception as exc:  # noqa: BLE001
            damaged.append(f"y {sy.start}:{sy.stop}, x {sx.start}:{sx.stop} ({type(exc).__name__})")
            continue
        if stored == 0:
            damaged.append(f"y {sy.start}:{sy.stop}, x {sx.start}:{sx.stop} (values written, digest missing)")
        elif stored != _chunk_digest({q: vals[q] for q in quantities}):
            damaged.append(f"y {sy.start}:{sy.stop}, x {sx.start}:{sx.stop} (values differ from their digest)")
        else:
            done[sy, sx] = True
    if damaged:
        more = f" and {len(damaged) - 3} more" if len(damaged) > 3 else ""
        print(f"warning: {store}: {len(damaged)} chunk(s) damaged or half written, recomputed: "
              f"{'; '.join(damaged[:3])}{more}", file=sys.stderr)
    return done


#: What a resumed store's code must match: the package's source digest, the ensembles' kernel (lanes, instruction
#: set, or the scalar reference) and the compiler (numba's version: it may move a chaotic member's last bits).
_CODE_KEYS = ("code_digest", "ensemble_kernel", "numba_version")


def code_attrs(kernel: str) -> dict[str, str]:
    """The store attributes :func:`_check_same_code` compares, for ensembles on ``kernel``."""
    import numba

    return {"code_digest": CODE_DIGEST, "ensemble_kernel": kernel, "numba_version": numba.__version__}


def check_worker_code(code: dict, kernel: str) -> None:
    """On a worker: refuse a task whose store's code (:func:`code_attrs` of the driver) is not this process's,
    so that a cluster of other versions, compilers or instruction sets does not fill one store."""
    mine = code_attrs(kernel)
    differ = [f"{k} {mine[k]}, the store's {code.get(k)}" for k in _CODE_KEYS if code.get(k) != mine[k]]
    if differ:
        import socket

        raise ConfigError(f"--scheduler: the worker on {socket.gethostname()} runs other code ({'; '.join(differ)}); "
                          "install the same ridechaos and numba on machines of one instruction set")


def _check_same_code(store: Path, old: dict, new: dict, mixed_code: bool) -> None:
    """Refuse to resume a store whose chunks other code computed (another ridechaos version or a local edit:
    :data:`ridechaos.io.CODE_DIGEST`; another kernel, lane count or instruction set: ``ensemble_kernel``; another
    compiler: ``numba_version``).  The
    lanes round otherwise than the reference and a code change may move a chaotic member's last bits, so the
    resumed map would mix chunks whose values no single run gives.  ``mixed_code``: resume anyway and append the
    resuming code to the store's ``mixed_code`` attribute (once), so that the mix is on record.  Called only
    when chunks remain to be computed: a finished store is read whatever code made it."""
    import sys
    import warnings

    differ = [f"{k} {old.get(k, 'unrecorded')} against {new[k]}" for k in _CODE_KEYS if old.get(k) != new[k]]
    if not differ:
        return
    if not mixed_code:
        raise ConfigError(f"--store: {store} was computed by other code ({'; '.join(differ)}); resuming would mix "
                          "its chunks with this code's: remove it, choose another store, or pass --mixed-code")
    import zarr

    entry = ", ".join(f"{k} {new[k]}" for k in _CODE_KEYS)
    try:
        group = zarr.open_group(str(store), mode="r+")
        before = group.attrs.get("mixed_code", "")
        if entry in before.split("; "):
            return
        group.attrs["mixed_code"] = "; ".join(filter(None, (before, entry)))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
            zarr.consolidate_metadata(str(store))
    except OSError as exc:
        from ..outputs import OutputFailed

        raise OutputFailed(f"could not update the store {store} ({exc.strerror or exc})") from None
    print(f"note: {store}: resuming chunks of other code ({'; '.join(differ)}), recorded in its mixed_code "
          "attribute", file=sys.stderr)


def _parameter_map(config, x, y, quantities, store, chunk, periods, transient, progress, max_chunks, scheduler,
                   controller, command_line, model="halfcar", mixed_code=False):
    import sys
    import warnings

    import xarray as xr

    from ..outputs import OutputFailed

    tmpl = _template(config, x, y, quantities, periods, transient, controller, command_line, model)
    if store.exists():
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
                old = xr.open_zarr(store)
        except Exception:
            raise ConfigError(f"--store: {store} exists but is not a readable map store") from None
        try:
            same = (old.attrs.get("config_digest") == tmpl.attrs["config_digest"]
                    and old.attrs.get("quantities") == tmpl.attrs["quantities"]
                    and old.attrs.get("controller", "none") == tmpl.attrs["controller"]
                    and old.attrs.get("model", "halfcar") == model
                    and old.attrs.get("periods") == periods and old.attrs.get("transient_periods") == transient
                    and old.sizes.get("x") == x.values.size and old.sizes.get("y") == y.values.size
                    and np.array_equal(old["x"].values, x.values) and np.array_equal(old["y"].values, y.values))
        except Exception:  # noqa: BLE001 - its axes cannot be read
            raise ConfigError(f"--store: {store} exists but its axes cannot be read; remove it") from None
        if not same:
            raise ConfigError(f"--store: {store} holds a different map (configuration, model, axes or quantities); "
                              "remove it or choose another store")
        enc = old["done"].encoding.get("chunks") or old["done"].encoding.get("preferred_chunks", {}).get("y")
        stored_chunk = int(old.attrs.get("chunk", enc[0] if isinstance(enc, (tuple, list)) else (enc or chunk)))
        if stored_chunk != chunk:
            print(f"note: {store} was made with --chunk {stored_chunk}; resuming with it", file=sys.stderr)
            chunk = stored_chunk
        done = _verified_done(store, old, quantities, chunk)
        if not done.all():
            _check_same_code(store, old.attrs, tmpl.attrs, mixed_code)
        if "chunk_digest" not in old.variables:  # a store of an older ridechaos: give it the digests now
            ny, nx = done.shape
            blocks0 = _blocks(ny, nx, chunk)
            dig = np.zeros((-(-ny // chunk), -(-nx // chunk)), np.int64)
            for (cy, cx), (sy, sx) in blocks0:
                if done[sy, sx].all():
                    dig[cy, cx] = _chunk_digest({q: old[q][sy, sx].values for q in quantities})
            try:
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
                    xr.Dataset({"chunk_digest": (("chunk_y", "chunk_x"), dig)}).to_zarr(
                        store, mode="a", encoding={"chunk_digest": {"chunks": (1, 1)}})
            except OSError as exc:
                raise OutputFailed(f"could not update the map store {store} ({exc.strerror or exc})") from None
    else:
        ny, nx = y.values.size, x.values.size
        tmpl["chunk_digest"] = (("chunk_y", "chunk_x"), np.zeros((-(-ny // chunk), -(-nx // chunk)), np.int64),
                                {"long_name": "SHA-256 (first 62 bits) of the chunk's values; 0: not written"})
        tmpl.attrs["chunk"] = chunk
        enc = {v: {"chunks": (chunk, chunk)} for v in tmpl.data_vars if v != "chunk_digest"}
        enc["chunk_digest"] = {"chunks": (1, 1)}
        try:
            tmpl.to_zarr(store, mode="w", encoding=enc)
        except OSError as exc:
            raise OutputFailed(f"could not create the map store {store} ({exc.strerror or exc})") from None
        done = np.zeros((ny, nx), dtype=bool)
    ny, nx = done.shape
    blocks = _blocks(ny, nx, chunk)
    args = (config.as_dict(), x.key, x.values, y.key, y.values, tuple(quantities), str(store), periods, transient,
            controller, model, {k: tmpl.attrs[k] for k in _CODE_KEYS})
    run_chunks(_compute_chunk, args, blocks, done, store, scheduler, progress, max_chunks)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        return xr.open_zarr(store)


def run_chunks(task, args, blocks, done, store, scheduler, progress, max_chunks=None) -> int:
    """Compute the blocks of a store not yet ``done`` with ``task(*args, sy, sx, cy, cx)`` (each writes its own
    region): in-process (``scheduler`` None or ``local``) or on dask.distributed (:func:`_run_distributed`);
    at most ``max_chunks`` of them (an interruption, for tests).  A failed write or a lost cluster raises
    :class:`ridechaos.outputs.OutputFailed` saying what is saved.  Returns the chunks still missing."""
    from ..outputs import OutputFailed

    todo = [b for b in blocks if not done[b[1]].all()]
    n_done = len(blocks) - len(todo)
    if max_chunks is not None:
        todo = todo[:max_chunks]
    if progress is not None:
        progress(n_done, len(blocks))

    def lost(what: str, exc: BaseException, written: int) -> OutputFailed:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else f"{type(exc).__name__}: {exc}"
        return OutputFailed(f"{what} ({why}); {written} of {len(blocks)} chunks are saved in {store}; rerun the same "
                            "command to compute the rest".replace("\n", " "))

    if scheduler in (None, "local"):
        for (cy, cx), (sy, sx) in todo:
            try:
                task(*args, sy, sx, cy, cx)
            except OSError as exc:
                raise lost(f"writing the chunk y {sy.start}:{sy.stop}, x {sx.start}:{sx.stop} failed", exc,
                           n_done) from None
            n_done += 1
            if progress is not None:
                progress(n_done, len(blocks))
    else:
        _run_distributed(scheduler, args, todo, progress, n_done, len(blocks), lost, task=task)
        n_done += len(todo)
    return len(blocks) - n_done


def _compute_chunk(values, xkey, xvals, ykey, yvals, quantities, store, periods, transient, controller, model,
                   code, sy, sx, cy=None, cx=None) -> None:
    """One task: the chunk's ensemble and its region writes, values, then ``done``, then the digest (run
    in-process or on a dask worker).  ``code``: the store's :func:`code_attrs`; a worker running other code
    refuses the chunk (:func:`check_worker_code`)."""
    import warnings

    import xarray as xr

    config = Config(values)
    check_worker_code(code, _kernel_description(config, controller))
    yy, xx = np.meshgrid(yvals[sy], xvals[sx], indexing="ij")
    ups = [{ykey: float(a), xkey: float(b)} for a, b in zip(yy.ravel(), xx.ravel())]
    qs = {}
    if any(q not in RIDE for q in quantities):
        if controller is None:
            res = ensemble(config, ups, periods=transient + periods, lle_periods=periods if "lle" in quantities else 0,
                           model=model)
        else:
            res = controlled_ensemble(config, controller, ups, on_periods=transient, periods=periods,
                                      undesigned="flag")
        qs = point_quantities(config, res, transient)
    if any(q in RIDE for q in quantities):
        qs |= ride_quantities(config, ups, controller, transient=transient, periods=periods)
    dtype = {q: (np.int8 if q in _INT else np.float64) for q in quantities}
    vals = {q: qs[q].reshape(yy.shape).astype(dtype[q]) for q in quantities}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        xr.Dataset({q: (("y", "x"), v) for q, v in vals.items()}).to_zarr(store, region={"y": sy, "x": sx})
        xr.Dataset({"done": (("y", "x"), np.ones(yy.shape, dtype=np.int8))}).to_zarr(store, region={"y": sy, "x": sx})
        if cy is not None:
            dig = np.array([[_chunk_digest(vals)]], dtype=np.int64)
            xr.Dataset({"chunk_digest": (("chunk_y", "chunk_x"), dig)}).to_zarr(
                store, region={"chunk_y": slice(cy, cy + 1), "chunk_x": slice(cx, cx + 1)})


def _run_distributed(scheduler: str, args, todo, progress, n_done: int, total: int, lost, task=None) -> None:
    """Submit one task per chunk to a dask.distributed cluster: ``processes`` (a local cluster of worker
    processes, one per core) or ``tcp://HOST:PORT`` (an existing scheduler).  ``task(*args, sy, sx, cy, cx)``
    computes and writes one chunk (default the map's :func:`_compute_chunk`).  Workers write their own regions;
    the client waits, resubmits a chunk dask gave up on (its workers died), and stops with
    :class:`ridechaos.outputs.OutputFailed` when the scheduler is lost or a chunk fails to be written."""
    import logging

    try:
        from dask.distributed import Client, LocalCluster, as_completed
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise ConfigError("--scheduler: dask.distributed is not installed") from None
    names = ["distributed", "tornado", "asyncio"] + [n for n in logging.root.manager.loggerDict
                                                     if n.startswith(("distributed.", "tornado."))]
    quiet = {name: logging.getLogger(name).level for name in names}
    for name in quiet:  # its reconnect attempts log tracebacks; the map says what happened in one line
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    cluster = None
    ok = False
    try:
        if scheduler == "processes":
            import os

            cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        elif scheduler.startswith("tcp://"):
            try:
                client = Client(scheduler, timeout=10)
            except (OSError, TimeoutError) as exc:
                raise ConfigError(f"--scheduler: cannot reach {scheduler} ({exc})") from None
        else:
            raise ConfigError(f"--scheduler: expected local, processes or tcp://HOST:PORT, got {scheduler!r}")
        try:
            attempts = {c: 0 for c, _ in todo}
            pending = {}

            def submit(sy, sx, cy, cx):
                attempts[(cy, cx)] += 1
                fut = client.submit(task or _compute_chunk, *args, sy, sx, cy, cx, pure=False)
                pending[fut.key] = (sy, sx, cy, cx)
                return fut

            seq = as_completed([submit(sy, sx, cy, cx) for (cy, cx), (sy, sx) in todo])
            for fut in seq:
                sy, sx, cy, cx = pending.pop(fut.key)
                where = f"y {sy.start}:{sy.stop}, x {sx.start}:{sx.stop}"
                try:
                    fut.result()
                except KilledWorker as exc:
                    if attempts[(cy, cx)] >= CHUNK_ATTEMPTS:
                        raise lost(f"the chunk {where} killed its workers {attempts[(cy, cx)]} times", exc,
                                   n_done) from None
                    seq.add(submit(sy, sx, cy, cx))
                    continue
                except FutureCancelledError as exc:
                    raise lost(f"the connection to the scheduler {scheduler} was lost", exc, n_done) from None
                except OSError as exc:
                    raise lost(f"writing the chunk {where} failed", exc, n_done) from None
                except (ConfigError, KeyboardInterrupt):
                    raise
                except Exception as exc:  # noqa: BLE001 - a worker's failure, reported in one line
                    raise lost(f"the chunk {where} failed on the cluster", exc, n_done) from None
                n_done += 1
                if progress is not None:
                    progress(n_done, total)
            ok = True
        finally:
            try:
                client.close(timeout=5)
            except Exception:  # noqa: BLE001 - a client whose scheduler is gone may time out closing
                pass
    finally:
        if cluster is not None:
            cluster.close()
        if ok:  # after a lost scheduler the client's loop may still log its reconnect attempts: kept quiet
            for name, level in quiet.items():
                logging.getLogger(name).setLevel(level)
