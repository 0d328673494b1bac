"""Parameter maps in the plane of two config keys: batched ensembles per chunk, a resumable Zarr store.

The grid (y, x) is cut into chunks; each chunk is one :func:`ridechaos.analysis.ensemble.ensemble` call
(all cores) and one region write of the store (``xarray.Dataset.to_zarr(region=...)``), its ``done``
flags written with its values.  Rerunning with the same store computes only the chunks not done; as
every member is deterministic, an interrupted and resumed map equals an uninterrupted one value for value.
The store records the configuration digest, the axes and the quantities, and refuses to resume a
different map.

Quantities: ``max_abs_x_b`` [m], ``max_abs_theta`` [rad] (over the last quarter of the run), ``lle``
[1/s] (the largest Lyapunov exponent, two-trajectory method, over ``periods`` more periods with the twin),
``period`` (stroboscopic period 1-8, 0 when none), ``converging`` (1 when that period is the one the
samples converge to without having settled yet, a slow transient: :func:`ridechaos.analysis.classify.converging_period`;
0 otherwise), ``regime`` (the code of
:data:`ridechaos.analysis.classify.LABELS`: the stroboscopic samples after the transient, classified by
period, then by the exponent when ``lle`` is mapped (chaotic above +:data:`LLE_RESOLUTION` unless the 0-1 test
says regular, K <= 0.5: then ``unresolved``, classify.py rule 4), else by the 0-1 test; ``non-physical`` beyond
the [validity] limits, ``diverged`` for failed runs).

With a controller (``controller=NAME``) every point runs ``transient`` periods uncontrolled, switches the
controller on and runs ``periods`` more (:func:`ridechaos.analysis.ensemble.controlled_ensemble`); the
regime and amplitudes are then those of the controlled motion (its second half), and three more
quantities exist: ``control_success`` (1 when the run completed and its stroboscopic samples converged to
one point, the ``strobe_converged`` criterion of ``ridechaos control``), ``force_rms_f`` and
``force_rms_r`` [N] (the actuator forces over the last quarter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import Config, ConfigError, SCHEMA
from ..io import provenance
from .classify import LABELS, classify_samples
from .ensemble import controlled_ensemble, ensemble

__all__ = ["QUANTITIES", "MapAxis", "parse_axis", "parameter_map"]

QUANTITIES = ("max_abs_x_b", "max_abs_theta", "period", "converging", "regime", "lle", "control_success",
              "force_rms_f", "force_rms_r")
CONTROL_ONLY = ("control_success", "force_rms_f", "force_rms_r")
_INT = ("period", "converging", "regime", "control_success")
_UNITS = {"lle": "1/s", "max_abs_theta": "rad", "max_abs_x_b": "m", "force_rms_f": "N", "force_rms_r": "N"}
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
    try:
        if ":" in rng:
            a, b, n = rng.split(":")
            a, b, n = float(a), float(b), int(n)
            if n < 1 or not (math.isfinite(a) and math.isfinite(b)) or n > 10**7:
                raise ValueError
            vals = np.linspace(a, b, n)
        else:
            vals = np.array([float(v) for v in rng.split(",")])
    except ValueError:
        raise ConfigError(f"{what}: expected START:STOP:COUNT (finite ends, 1 <= COUNT <= 1e7) or a comma list, "
                          f"got {rng!r}") from None
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ConfigError(f"{what}: the values must be finite, got {rng!r}")
    return MapAxis(key, vals)


def point_quantities(config: Config, res, transient: int) -> dict[str, np.ndarray]:
    """Every map quantity per member of an (optionally controlled) ensemble result (module docstring)."""
    n = len(res.updates)
    controlled = hasattr(res, "converged")
    out = {"max_abs_x_b": res.max_abs[:, 0].copy(), "max_abs_theta": res.max_abs[:, 1].copy(),
           "period": np.zeros(n, dtype=np.int8), "converging": np.zeros(n, dtype=np.int8),
           "regime": np.zeros(n, dtype=np.int8),
           "lle": res.lle.copy() if getattr(res, "lle", None) is not None else np.full(n, np.nan)}
    names = res.names
    i_sf, i_sr = names.index("suspension_deflection_f"), names.index("suspension_deflection_r")
    if controlled:
        out["control_success"] = (res.converged & (res.codes == 0)).astype(np.int8)
        out["force_rms_f"] = res.rms[:, names.index("u_f")].copy()
        out["force_rms_r"] = res.rms[:, names.index("u_r")].copy()
        first = res.on_periods + res.periods // 2  # the controlled motion's second half
    else:
        first = transient
    v = config.validity
    for i in range(n):
        if res.codes[i] != 0:
            out["regime"][i] = LABELS.index("diverged")
            for q in ("max_abs_x_b", "max_abs_theta", "force_rms_f", "force_rms_r"):
                if q in out:
                    out[q][i] = math.nan
            continue
        s = res.strobe[i, first:]
        if res.max_abs[i, 1] > v.theta_max or max(res.max_abs[i, i_sf], res.max_abs[i, i_sr]) > v.suspension_travel:
            out["regime"][i] = LABELS.index("non-physical")
            continue
        lam = out["lle"][i]
        band = (lam - LLE_RESOLUTION, lam + LLE_RESOLUTION) if np.isfinite(lam) else None
        try:  # against the motion's amplitude, not the samples'; with the exponent when it was mapped
            c = classify_samples(s, scale=res.max_abs[i, :8], lyapunov_band=band)
        except ConfigError:
            out["regime"][i] = LABELS.index("unresolved")
            continue
        out["period"][i] = c.period
        out["converging"][i] = int(c.converging)
        out["regime"][i] = LABELS.index(c.label)
    return out


def _template(config, x: MapAxis, y: MapAxis, quantities, periods, transient, controller=None, command_line=None):
    import xarray as xr

    shape = (y.values.size, x.values.size)
    data = {}
    for q in quantities:
        if q in _INT:
            attrs = {"long_name": q}
            if q == "regime":
                attrs.update(flag_values=list(range(len(LABELS))), flag_meanings=" ".join(LABELS))
            if q == "control_success":
                attrs.update(flag_values=[0, 1], flag_meanings="failed converged")
            if q == "converging":
                attrs.update(flag_values=[0, 1], flag_meanings="settled_or_not_periodic converging_to_the_period")
            data[q] = (("y", "x"), np.full(shape, -1, dtype=np.int8), attrs)
        else:
            data[q] = (("y", "x"), np.full(shape, np.nan),
                       {"units": _UNITS[q], "nan_meaning": "not computed yet (done = 0), or the run failed "
                                                            "(regime = diverged)"})
    data["done"] = (("y", "x"), np.zeros(shape, dtype=np.int8), {"long_name": "point computed (1)"})
    return xr.Dataset(data, coords={"x": ("x", x.values, {"key": x.key, "units": x.units}),
                                    "y": ("y", y.values, {"key": y.key, "units": y.units})},
                      attrs={"config_digest": config.digest(), "x_key": x.key, "y_key": y.key,
                             "quantities": ",".join(quantities), "periods": periods, "transient_periods": transient,
                             "controller": controller or "none",
                             **provenance(command_line, config),
                             "config_toml": config.to_toml()})


def check_request(quantities, controller: str | None, periods: int, chunk: int = 1,
                  scheduler: str | None = None) -> str | None:
    """Validate a map request (quantities against the controller, chunk, scheduler); returns the controller
    (None for the passive car)."""
    if chunk < 1:
        raise ConfigError(f"--chunk: must be >= 1, got {chunk}")
    if not (scheduler in (None, "local", "processes") or scheduler.startswith("tcp://")):
        raise ConfigError(f"--scheduler: expected local, processes or tcp://HOST:PORT, got {scheduler!r}")
    for q in quantities or ("",):
        if q not in QUANTITIES:
            raise ConfigError(f"--quantity: {q!r} is not one of {', '.join(QUANTITIES)}")
    if controller == "passive":
        controller = None
    if controller is None and any(q in CONTROL_ONLY for q in quantities):
        raise ConfigError(f"--quantity: {', '.join(CONTROL_ONLY)} need --controller")
    if controller is not None:
        from ..control.closedloop import CONTROLLERS

        if controller not in CONTROLLERS:
            raise ConfigError(f"--controller: {controller!r} is not one of {', '.join(CONTROLLERS)}")
        if hasattr(CONTROLLERS[controller], "per_period"):
            raise ConfigError(f"--controller: {controller} sets its input once per period, which the batched "
                              "kernel does not do; run it with ridechaos control")
        if "lle" in quantities:
            raise ConfigError("--quantity: lle is not mapped with a controller (the closed loop is a delay "
                              "equation; use control_success, or ridechaos control for its exponent)")
        if periods < 8:
            raise ConfigError(f"--periods: a controlled map needs >= 8 controlled periods, got {periods}")
    return controller


def parameter_map(config: Config, x: MapAxis, y: MapAxis, *, quantities=("regime", "max_abs_x_b"),
                  store: str | Path, chunk: int = 16, periods: int = 100, transient: int = 100,
                  progress=None, max_chunks: int | None = None, scheduler: str | None = None,
                  controller: str | None = None, command_line: list[str] | None = None):
    """Compute (or resume) the map into the Zarr ``store``; returns the opened dataset.  ``scheduler``:
    None / ``local`` (in-process, the ensembles use all cores), ``processes`` (a local dask.distributed
    cluster) or ``tcp://HOST:PORT`` (an existing dask.distributed scheduler; the store must be reachable from
    the workers).  ``max_chunks`` stops after that many computed chunks (an interruption, for tests).
    ``controller``: map the closed loop of that controller (module docstring); None or ``passive`` for
    the passive car."""
    import xarray as xr

    controller = check_request(quantities, controller, periods, chunk, scheduler)
    store = Path(store)
    tmpl = _template(config, x, y, tuple(quantities), periods, transient, controller, command_line)
    if store.exists():
        try:
            old = xr.open_zarr(store)
        except Exception:
            raise ConfigError(f"--store: {store} exists but is not a readable map store") from None
        same = (old.attrs.get("config_digest") == tmpl.attrs["config_digest"]
                and old.attrs.get("quantities") == tmpl.attrs["quantities"]
                and old.attrs.get("controller", "none") == tmpl.attrs["controller"]
                and old.attrs.get("periods") == periods and old.attrs.get("transient_periods") == transient
                and old.sizes.get("x") == x.values.size and old.sizes.get("y") == y.values.size
                and np.array_equal(old["x"].values, x.values) and np.array_equal(old["y"].values, y.values))
        if not same:
            raise ConfigError(f"--store: {store} holds a different map (configuration, axes or quantities); "
                              "remove it or choose another store")
        done = old["done"].values.astype(bool)
    else:
        enc = {v: {"chunks": (chunk, chunk)} for v in tmpl.data_vars}
        tmpl.to_zarr(store, mode="w", encoding=enc)
        done = np.zeros((y.values.size, x.values.size), dtype=bool)
    ny, nx = done.shape
    blocks = [(slice(j, min(j + chunk, ny)), slice(i, min(i + chunk, nx)))
              for j in range(0, ny, chunk) for i in range(0, nx, chunk)]
    todo = [b for b in blocks if not done[b].all()]
    if max_chunks is not None:
        todo = todo[:max_chunks]
    args = (config.as_dict(), x.key, x.values, y.key, y.values, tuple(quantities), str(store), periods, transient,
            controller)
    n_done = len(blocks) - len(todo)
    if progress is not None:
        progress(n_done, len(blocks))
    if scheduler in (None, "local"):
        for sy, sx in todo:
            _compute_chunk(*args, sy, sx)
            n_done += 1
            if progress is not None:
                progress(n_done, len(blocks))
    else:
        _run_distributed(scheduler, args, todo, progress, n_done, len(blocks))
    return xr.open_zarr(store)


def _compute_chunk(values, xkey, xvals, ykey, yvals, quantities, store, periods, transient, controller, sy,
                   sx) -> None:
    """One task: the chunk's ensemble and its region write (run in-process or on a dask worker)."""
    import warnings

    import xarray as xr

    config = Config(values)
    yy, xx = np.meshgrid(yvals[sy], xvals[sx], indexing="ij")
    ups = [{ykey: float(a), xkey: float(b)} for a, b in zip(yy.ravel(), xx.ravel())]
    if controller is None:
        res = ensemble(config, ups, periods=transient + periods, lle_periods=periods if "lle" in quantities else 0)
    else:
        res = controlled_ensemble(config, controller, ups, on_periods=transient, periods=periods)
    qs = point_quantities(config, res, transient)
    dtype = {q: (np.int8 if q in _INT else np.float64) for q in quantities}
    region = xr.Dataset({q: (("y", "x"), qs[q].reshape(yy.shape).astype(dtype[q])) for q in quantities}
                        | {"done": (("y", "x"), np.ones(yy.shape, dtype=np.int8))})
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        region.to_zarr(store, region={"y": sy, "x": sx})


def _run_distributed(scheduler: str, args, todo, progress, n_done: int, total: int) -> None:
    """Submit one task per chunk to a dask.distributed cluster: ``processes`` (a local cluster of worker
    processes, one per core) or ``tcp://HOST:PORT`` (an existing scheduler).  Workers write their own regions;
    the client only waits."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError("--scheduler: dask.distributed is not installed") from None
    cluster = None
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
        futures = [client.submit(_compute_chunk, *args, sy, sx, pure=False) for sy, sx in todo]
        for fut in as_completed(futures):
            fut.result()
            n_done += 1
            if progress is not None:
                progress(n_done, total)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
