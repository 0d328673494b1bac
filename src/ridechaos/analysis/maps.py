"""Parameter maps in the plane of two config keys: batched ensembles per chunk, a resumable Zarr store.

The grid (y, x) is cut into chunks; each chunk is one :func:`ridechaos.analysis.ensemble.ensemble` call
(all cores) and one region write of the store (``xarray.Dataset.to_zarr(region=...)``), its ``done``
flags written with its values.  Rerunning with the same store computes only the chunks not done; as
every member is deterministic, an interrupted and resumed map equals an uninterrupted one value for value.
The store records the configuration digest, the axes and the quantities, and refuses to resume a
different map.

Quantities: ``max_abs_x_b`` [m], ``max_abs_theta`` [rad] (over the last quarter of the run), ``lle``
[1/s] (the largest Lyapunov exponent, two-trajectory method, over ``periods`` more periods with the twin),
``period`` (stroboscopic period 1-8, 0 when none), ``regime`` (the code of
:data:`ridechaos.analysis.classify.LABELS`: the stroboscopic samples after the transient, classified by
period and the 0-1 test; ``non-physical`` beyond the [validity] limits, ``diverged`` for failed runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import Config, ConfigError, SCHEMA
from .classify import LABELS, classify_samples
from .ensemble import ensemble

__all__ = ["QUANTITIES", "MapAxis", "parse_axis", "parameter_map"]

QUANTITIES = ("max_abs_x_b", "max_abs_theta", "period", "regime", "lle")
_KEYS = {k.dotted: k for k in SCHEMA}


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
            if n < 1:
                raise ValueError
            vals = np.linspace(a, b, n)
        else:
            vals = np.array([float(v) for v in rng.split(",")])
    except ValueError:
        raise ConfigError(f"{what}: expected START:STOP:COUNT (COUNT >= 1) or a comma list, got {rng!r}") from None
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ConfigError(f"{what}: the values must be finite, got {rng!r}")
    return MapAxis(key, vals)


def _quantities(config: Config, res, transient: int) -> dict[str, np.ndarray]:
    n = len(res.updates)
    out = {"max_abs_x_b": res.max_abs[:, 0].copy(), "max_abs_theta": res.max_abs[:, 1].copy(),
           "period": np.zeros(n, dtype=np.int8), "regime": np.zeros(n, dtype=np.int8),
           "lle": res.lle.copy() if res.lle is not None else np.full(n, np.nan)}
    names = res.names
    i_sf, i_sr = names.index("suspension_deflection_f"), names.index("suspension_deflection_r")
    v = config.validity
    for i in range(n):
        if res.codes[i] != 0:
            out["regime"][i] = LABELS.index("diverged")
            out["max_abs_x_b"][i] = out["max_abs_theta"][i] = math.nan
            continue
        s = res.strobe[i, transient:]
        if res.max_abs[i, 1] > v.theta_max or max(res.max_abs[i, i_sf], res.max_abs[i, i_sr]) > v.suspension_travel:
            out["regime"][i] = LABELS.index("non-physical")
            continue
        try:
            c = classify_samples(s, scale=res.max_abs[i, :8])  # the motion's amplitude, not the samples'
        except ConfigError:
            out["regime"][i] = LABELS.index("unresolved")
            continue
        out["period"][i] = c.period
        out["regime"][i] = LABELS.index(c.label)
    return out


def _template(config, x: MapAxis, y: MapAxis, quantities, periods, transient):
    import xarray as xr

    shape = (y.values.size, x.values.size)
    data = {}
    for q in quantities:
        if q in ("period", "regime"):
            attrs = {"long_name": q}
            if q == "regime":
                attrs.update(flag_values=list(range(len(LABELS))), flag_meanings=" ".join(LABELS))
            data[q] = (("y", "x"), np.full(shape, -1, dtype=np.int8), attrs)
        else:
            data[q] = (("y", "x"), np.full(shape, np.nan),
                       {"units": "1/s" if q == "lle" else ("rad" if "theta" in q else "m")})
    data["done"] = (("y", "x"), np.zeros(shape, dtype=np.int8), {"long_name": "point computed (1)"})
    return xr.Dataset(data, coords={"x": ("x", x.values, {"key": x.key, "units": x.units}),
                                    "y": ("y", y.values, {"key": y.key, "units": y.units})},
                      attrs={"config_digest": config.digest(), "x_key": x.key, "y_key": y.key,
                             "quantities": ",".join(quantities), "periods": periods, "transient_periods": transient,
                             "config_toml": config.to_toml()})


def parameter_map(config: Config, x: MapAxis, y: MapAxis, *, quantities=("regime", "max_abs_x_b"),
                  store: str | Path, chunk: int = 16, periods: int = 100, transient: int = 100,
                  progress=None, max_chunks: int | None = None, scheduler: str | None = None):
    """Compute (or resume) the map into the Zarr ``store``; returns the opened dataset.  ``scheduler``:
    None / ``local`` (in-process, the ensembles use all cores), ``processes`` (a local dask.distributed
    cluster) or ``tcp://HOST:PORT`` (an existing dask.distributed scheduler; the store must be reachable from
    the workers).  ``max_chunks`` stops after that many computed chunks (an interruption, for tests)."""
    import xarray as xr

    for q in quantities:
        if q not in QUANTITIES:
            raise ConfigError(f"--quantity: {q!r} is not one of {', '.join(QUANTITIES)}")
    if chunk < 1:
        raise ConfigError(f"--chunk: must be >= 1, got {chunk}")
    store = Path(store)
    tmpl = _template(config, x, y, tuple(quantities), periods, transient)
    if store.exists():
        try:
            old = xr.open_zarr(store)
        except Exception:
            raise ConfigError(f"--store: {store} exists but is not a readable map store") from None
        same = (old.attrs.get("config_digest") == tmpl.attrs["config_digest"]
                and old.attrs.get("quantities") == tmpl.attrs["quantities"]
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
    args = (config.as_dict(), x.key, x.values, y.key, y.values, tuple(quantities), str(store), periods, transient)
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


def _compute_chunk(values, xkey, xvals, ykey, yvals, quantities, store, periods, transient, sy, sx) -> None:
    """One task: the chunk's ensemble and its region write (run in-process or on a dask worker)."""
    import warnings

    import xarray as xr

    config = Config(values)
    yy, xx = np.meshgrid(yvals[sy], xvals[sx], indexing="ij")
    ups = [{ykey: float(a), xkey: float(b)} for a, b in zip(yy.ravel(), xx.ravel())]
    res = ensemble(config, ups, periods=transient + periods, lle_periods=periods if "lle" in quantities else 0)
    qs = _quantities(config, res, transient)
    dtype = {q: (np.int8 if q in ("period", "regime") else np.float64) for q in quantities}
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
