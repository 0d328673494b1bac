"""Big basin slices of the car: the members' runs chunked into a resumable Zarr store (on dask like ``map``), then
the attractors found over the whole slice (:mod:`ridechaos.analysis.basins`).

The store holds, per grid point, the recorded stroboscopic samples ``samples`` (y, x, sample, state), the run
code ``code``, the recorded stretch's window statistics ``max_abs`` (y, x, channel) and output-nonpositive
fractions ``nonpositive`` (y, x, output), and ``done``; each chunk is written values first, then ``done``,
then its ``chunk_digest``, and a chunk counts as done on resume only when its values match their digest (the
faults of :func:`ridechaos.studies.maps.parameter_map`, with the same lock, verification and dask
resubmission).  The attractor identification needs every member, so it runs once all chunks are in: it
reads the store and is recomputed (deterministically) by every completed run.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..config import Config, ConfigError
from ..analysis.basins import SliceAxis
from ..io import provenance
from .maps import (_CODE_KEYS, _blocks, _check_same_code, _chunk_digest, _verified_done, check_worker_code,
                   code_attrs, parse_range, run_chunks)

__all__ = ["basins_study", "parse_slice_axis"]

_VARS = ("samples", "code", "max_abs", "nonpositive")


def parse_slice_axis(text: str, names, what: str) -> SliceAxis:
    """``NAME=START:STOP:COUNT`` with NAME a state name or ``phase``."""
    name, sep, rng = text.partition("=")
    name = name.strip()
    if not sep or (name not in names and name != "phase"):
        raise ConfigError(f"{what}: expected NAME=START:STOP:COUNT with NAME one of {', '.join(names)} or phase, "
                          f"got {text!r}")
    vals = parse_range(rng, what, max_count=4096)
    return SliceAxis(name, vals)


def _problem_and_base(config: Config, base: str):
    from ..analysis.basins import CarProblem, orbit_states
    from ..analysis.orbits import find_periodic_orbit

    problem = CarProblem(config)
    if base == "rest":
        return problem, None, None
    orb = find_periodic_orbit(config)
    if not orb.success:
        raise ConfigError(f"--base orbit: no period-1 orbit from rest ({orb.message})")
    return problem, None, (lambda steps: orbit_states(problem, orb.x0, steps))


def _template(config, xaxis, yaxis, transient, record, base, command_line, kernel):
    import xarray as xr

    from ..models.halfcar import OUTPUT_NAMES, STATE_NAMES

    ny, nx = yaxis.values.size, xaxis.values.size
    n, nm = len(STATE_NAMES), len(OUTPUT_NAMES)
    ds = xr.Dataset(
        {"samples": (("y", "x", "sample", "state"), np.full((ny, nx, record, n), np.nan),
                     {"long_name": "state at the end of each recorded forcing period (phase 0)"}),
         "code": (("y", "x"), np.full((ny, nx), -1, np.int8), {"long_name": "run code (0 completed)"}),
         "max_abs": (("y", "x", "channel"), np.full((ny, nx, n + nm), np.nan)),
         "nonpositive": (("y", "x", "output"), np.full((ny, nx, nm), np.nan)),
         "done": (("y", "x"), np.zeros((ny, nx), np.int8))},
        coords={"x": ("x", xaxis.values, {"name": xaxis.name}), "y": ("y", yaxis.values, {"name": yaxis.name})},
        attrs={"config_digest": config.digest(), "x_name": xaxis.name, "y_name": yaxis.name,
               "states": ",".join(STATE_NAMES), "channels": ",".join(STATE_NAMES + OUTPUT_NAMES),
               "outputs": ",".join(OUTPUT_NAMES),
               "transient_periods": transient, "record_periods": record, "base": base,
               **provenance(command_line or [], config), **code_attrs(kernel)})
    return ds


def _compute_chunk(values, xname, xvals, yname, yvals, transient, record, base, store, code, sy, sx, cy=None,
                   cx=None) -> None:
    """One task: the chunk's members, written values, then done, then the digest; ``code`` the store's
    :func:`~ridechaos.studies.maps.code_attrs` (a dask worker running other code refuses the chunk)."""
    import xarray as xr

    from ..analysis.basins import SliceAxis, integrate_members, start_states

    config = Config(values)
    problem, fixed, orbit = _problem_and_base(config, base)
    check_worker_code(code, problem.kernel)
    xa, ya = SliceAxis(xname, np.asarray(xvals)[sx]), SliceAxis(yname, np.asarray(yvals)[sy])
    Y0, S0 = start_states(problem, xa, ya, fixed, orbit)
    S, codes, mx, nonpos = integrate_members(problem, Y0, S0, transient, record)
    shape = (ya.values.size, xa.values.size)
    vals = {"samples": S.reshape(shape + S.shape[1:]), "code": np.clip(codes, -1, 127).astype(np.int8).reshape(shape),
            "max_abs": mx.reshape(shape + mx.shape[1:]), "nonpositive": nonpos.reshape(shape + nonpos.shape[1:])}
    dims = {"samples": ("y", "x", "sample", "state"), "code": ("y", "x"), "max_abs": ("y", "x", "channel"),
            "nonpositive": ("y", "x", "output")}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        xr.Dataset({q: (dims[q], v) for q, v in vals.items()}).to_zarr(store, region={"y": sy, "x": sx})
        xr.Dataset({"done": (("y", "x"), np.ones(shape, np.int8))}).to_zarr(store, region={"y": sy, "x": sx})
        if cy is not None:
            dig = np.array([[_chunk_digest(vals)]], dtype=np.int64)
            xr.Dataset({"chunk_digest": (("chunk_y", "chunk_x"), dig)}).to_zarr(
                store, region={"chunk_y": slice(cy, cy + 1), "chunk_x": slice(cx, cx + 1)})


def _fill(store: Path, config, xaxis, yaxis, transient, record, base, chunk, scheduler, progress, max_chunks,
          command_line, kernel, mixed_code=False):
    import xarray as xr

    from ..outputs import OutputFailed

    tmpl = _template(config, xaxis, yaxis, transient, record, base, command_line, kernel)
    if store.exists():
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
                old = xr.open_zarr(store)
            same = (old.attrs.get("config_digest") == tmpl.attrs["config_digest"]
                    and all(old.attrs.get(a) == tmpl.attrs[a] for a in ("x_name", "y_name", "transient_periods",
                                                                         "record_periods", "base"))
                    and np.array_equal(old["x"].values, xaxis.values) and np.array_equal(old["y"].values, yaxis.values))
        except Exception:  # noqa: BLE001 - not a store, or its axes cannot be read
            raise ConfigError(f"--store: {store} exists but is not a readable basin store") from None
        if not same:
            raise ConfigError(f"--store: {store} holds a different slice (configuration, axes or run lengths); "
                              "remove it or choose another store")
        chunk = int(old.attrs.get("chunk", chunk))
        done = _verified_done(store, old, _VARS, chunk)
        if not done.all():
            _check_same_code(store, old.attrs, tmpl.attrs, mixed_code)
    else:
        ny, nx = yaxis.values.size, xaxis.values.size
        tmpl["chunk_digest"] = (("chunk_y", "chunk_x"), np.zeros((-(-ny // chunk), -(-nx // chunk)), np.int64))
        tmpl.attrs["chunk"] = chunk
        enc = {"samples": {"chunks": (chunk, chunk, record, 8)}, "code": {"chunks": (chunk, chunk)},
               "max_abs": {"chunks": (chunk, chunk, tmpl.sizes["channel"])},
               "nonpositive": {"chunks": (chunk, chunk, tmpl.sizes["output"])}, "done": {"chunks": (chunk, chunk)},
               "chunk_digest": {"chunks": (1, 1)}}
        try:
            tmpl.to_zarr(store, mode="w", encoding=enc)
        except OSError as exc:
            raise OutputFailed(f"could not create the basin store {store} ({exc.strerror or exc})") from None
        done = np.zeros((ny, nx), dtype=bool)
    args = (config.as_dict(), xaxis.name, xaxis.values, yaxis.name, yaxis.values, transient, record, base,
            str(store), {k: tmpl.attrs[k] for k in _CODE_KEYS})
    return run_chunks(_compute_chunk, args, _blocks(*done.shape, chunk), done, store, scheduler, progress,
                      max_chunks)  # chunks still missing (max_chunks)


def basins_study(config: Config, xaxis, yaxis, *, store, chunk: int = 32, transient: int = 200, record: int = 32,
                 base: str = "rest", scheduler: str | None = None, progress=None, max_chunks: int | None = None,
                 box: int = 5, cell: float = 0.02, stability_samples: int = 0, margin: dict | None = None,
                 command_line=None, mixed_code: bool = False):
    """The basins of the car on a slice (:mod:`ridechaos.analysis.basins`), its runs in the resumable ``store``;
    returns a :class:`~ridechaos.analysis.basins.BasinSlice`, or None when ``max_chunks`` stopped it first.
    ``stability_samples`` > 0 adds basin stability, ``margin`` (keyword arguments of
    :func:`~ridechaos.analysis.basins.disturbance_margin`) the disturbance margin.  A store with chunks left that
    other code computed (its ``code_digest``, ``ensemble_kernel`` or ``numba_version``) is resumed only with
    ``mixed_code`` (:func:`ridechaos.studies.maps._check_same_code`)."""
    import xarray as xr

    from ..analysis.basins import _check_runs, analyse, basin_stability, disturbance_margin, small_orbit
    from ..outputs import exclusive

    _check_runs(transient, record)
    if base not in ("rest", "orbit"):
        raise ConfigError(f"--base: expected rest or orbit, got {base!r}")
    if chunk < 1:
        raise ConfigError(f"--chunk: must be >= 1, got {chunk}")
    if xaxis.name == yaxis.name:
        raise ConfigError("--x/--y: give two different slice axes")
    problem, fixed, orbit = _problem_and_base(config, base)  # refuses a bad configuration before any file
    store = Path(store)
    with exclusive(store.parent / f".{store.name}.lock", f"the basin store {store}", "--store"), \
            warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        missing = _fill(store, config, xaxis, yaxis, transient, record, base, chunk, scheduler, progress, max_chunks,
                        command_line, problem.kernel, mixed_code)
    if missing:
        return None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        ds = xr.open_zarr(store)
        S = ds["samples"].values
        codes = ds["code"].values.astype(np.int64)
        mx = ds["max_abs"].values
        nonpos = ds["nonpositive"].values
    ny, nx = codes.shape
    sl = analyse(problem, xaxis, yaxis, S.reshape(ny * nx, record, -1), codes.ravel(),
                 mx.reshape(ny * nx, -1), nonpos.reshape(ny * nx, -1), cell=cell, box=box)
    sl.info = {"transient_periods": transient, "record_periods": record, "cell": cell, "base": base,
               "store": str(store)}
    kw = dict(base=fixed, base_orbit=orbit, transient=transient, record=record, cell=cell)
    if stability_samples:
        sl.stability = basin_stability(sl, problem, samples=stability_samples, **kw)
    if margin is not None:
        kw.pop("base")
        kw.pop("base_orbit")
        if small_orbit(sl) is None:
            sl.margin = {"skipped": "the slice has no periodic attractor whose margin could be measured"}
        else:
            sl.margin = disturbance_margin(sl, problem, **margin, **kw)
    return sl
