"""What `ridechaos explore` shows, computed by the compiled kernels and nothing else (no web dependency here).

* :func:`overview`: an orbit diagram over one key: the stroboscopic samples of x_b after a transient for every
  value, all values in one batched ensemble (SIMD lanes; :func:`ridechaos.analysis.ensemble.ensemble`), or the
  data of a ``ridechaos sweep --out`` file or a ``ridechaos map`` store (:func:`open_overview`).
* :func:`detail`: one run at one configuration: ``ridechaos simulate`` (passive) or the closed loop of
  ``control.kind`` (``ridechaos control``), with its time series, phase portrait (x_b, v_b), Poincare section
  (the stroboscopic samples), the power spectrum of x_b (Welch), the classifier's regime from the samples
  (:func:`ridechaos.analysis.classify.classify_samples`: period, or the 0-1 test), the validity flags; the
  largest Lyapunov exponent on request (:func:`lyapunov_of`).

The detail's run is exactly what the command line runs for the same configuration (:meth:`Detail.to_dataset` is
the command's NetCDF), so an exported TOML reproduces it (tests/test_explore.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, ConfigError

__all__ = ["DETAIL_PERIODS", "Detail", "Overview", "detail", "lyapunov_of", "open_overview", "overview"]

#: Forcing periods of a detail run (the issue's 200: a warm run shows within 1 s).
DETAIL_PERIODS = 200
#: The periods of the detail's plots: the time series shows the last TIME_PERIODS, the phase portrait and the
#: spectrum the last half of the run.
TIME_PERIODS = 10
#: Samples kept per forcing period of the detail's trajectory (``ridechaos simulate --stride``).
SAMPLES_PER_PERIOD = 100


@dataclass
class Overview:
    """An orbit diagram: ``key`` values ``x`` (m,) and the samples ``y`` (m, k) of ``quantity`` at each (NaN where
    the member failed); or a regime map (``image`` (ny, nx) regime codes over ``x`` by ``y2`` of ``key2``)."""

    key: str
    x: np.ndarray
    y: np.ndarray
    quantity: str = "x_b [m] (stroboscopic)"
    source: str = "computed"
    key2: str | None = None
    y2: np.ndarray | None = None
    image: np.ndarray | None = None
    labels: tuple = ()


def overview(config: Config, key: str = "road.frequency", lo: float | None = None, hi: float | None = None,
             n: int = 120, *, transient: int = 100, record: int = 24) -> Overview:
    """The orbit diagram of x_b over ``n`` values of ``key`` in [lo, hi] (default the sweep range): every value
    from rest for ``transient`` + ``record`` periods in one ensemble call, the last ``record`` samples kept."""
    from ..analysis.ensemble import ensemble

    if key not in config.as_dict() or isinstance(config[key], (str, bool)):
        raise ConfigError(f"--key: {key!r} is not a numeric configuration key")
    lo = config.sweep.fmin if lo is None else float(lo)
    hi = config.sweep.fmax if hi is None else float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or n < 2:
        raise ConfigError(f"overview: needs lo < hi and at least 2 values, got {lo!r}, {hi!r}, {n!r}")
    x = np.linspace(lo, hi, int(n))
    res = ensemble(config, [{key: float(v)} for v in x], periods=transient + record)
    y = np.array(res.strobe[:, -record:, 0], dtype=float)
    y[res.codes != 0] = np.nan
    return Overview(key, x, y)


def open_overview(path) -> Overview:
    """The overview of a ``ridechaos sweep --out`` NetCDF (max |x_b| up and down over its swept key) or of a
    ``ridechaos map`` Zarr store (its regime codes over its two keys).  ConfigError for anything else."""
    import xarray as xr

    from pathlib import Path

    p = Path(path)
    if not p.exists():
        raise ConfigError(f"--open: {p} does not exist")
    try:
        ds = xr.open_zarr(p) if p.is_dir() else xr.load_dataset(p)
    except Exception as exc:  # any reader error: not a file the explorer opens
        raise ConfigError(f"--open: cannot read {p} ({type(exc).__name__})") from None
    if "regime" in ds and "x" in ds.coords and "y" in ds.coords:
        from ..analysis.classify import LABELS

        reg = np.asarray(ds["regime"].values)
        return Overview(str(ds["x"].attrs.get("key", "x")), np.asarray(ds["x"].values, float), np.empty((0, 0)),
                        "regime", f"map {p.name}", str(ds["y"].attrs.get("key", "y")),
                        np.asarray(ds["y"].values, float), reg.T if reg.shape[0] == ds["x"].size else reg,
                        tuple(LABELS))
    if "max_abs_x_b" in ds and "direction" in ds["max_abs_x_b"].dims:
        v = ds["max_abs_x_b"].transpose("direction", ...)
        dim = v.dims[1]
        x = np.asarray(ds[dim].values, float)
        y = np.asarray(v.values, float).T  # (m, 2): up, down
        key = str(ds.attrs.get("param", f"road.{dim}"))
        return Overview(key, x, y, "max |x_b| [m] (up and down sweep)", f"sweep {p.name}")
    raise ConfigError(f"--open: {p} is neither a `ridechaos sweep --out` file nor a `ridechaos map` store")


@dataclass
class Detail:
    """One run at ``config`` and what the explorer draws from it (SI units).

    ``t`` (m,) [s] and ``y`` (m, 8) states over the whole run (every ``stride``-th step); ``strobe`` (k, 8) the
    stroboscopic samples; ``regime`` the classifier's label with its ``reasons``; ``flags`` the validity flags
    (one line each); ``spectrum`` (f [Hz], PSD [m^2/Hz]) of x_b over the last half; ``run`` the run itself
    (``SimulationResult`` or ``ControlledRun``)."""

    config: Config
    controller: str
    t: np.ndarray
    y: np.ndarray
    strobe: np.ndarray
    period: float
    regime: str
    reasons: tuple
    flags: list
    spectrum: tuple
    success: bool
    message: str
    wall_s: float
    run: object = field(repr=False, default=None)

    @property
    def title(self) -> str:
        f = self.config.road.frequency
        return f"{self.controller}, f = {f:.3f} Hz, A = {self.config.road.amplitude:.3f} m: {self.regime}"

    def to_dataset(self):
        """The NetCDF the command line writes for this run (``simulate --stride`` or ``control``)."""
        return self.run.to_dataset()

    def command(self) -> str:
        """The command that reproduces the run from the exported configuration ``explore.toml``."""
        if self.controller == "passive":
            return (f"ridechaos simulate --config explore.toml --periods {DETAIL_PERIODS} "
                    f"--stride {stride_of(self.config)} --out run.nc")
        return f"ridechaos control --config explore.toml --controller {self.controller} --no-lle --out run.nc"


def stride_of(config: Config) -> int:
    return max(1, config.solver.steps_per_period // SAMPLES_PER_PERIOD)


def detail(config: Config, *, periods: int = DETAIL_PERIODS, y0: np.ndarray | None = None) -> Detail:
    """The run of ``config`` (passive when ``control.kind`` is ``passive``, from rest or from ``y0`` at t = 0;
    else its closed loop: ``control.on_periods`` off, then ``control.periods`` on) and its pictures."""
    import time

    from ..analysis.classify import classify_samples
    from ..analysis.spectrum import power_spectrum
    from ..roads import make_road

    T = make_road(config).period
    if T is None:
        raise ConfigError(f"road.kind: the explorer needs a periodic road, got {config.road.kind!r}")
    stride = stride_of(config)
    name = config.control.kind
    t0 = time.perf_counter()
    if name == "passive":
        from ..simulation import simulate

        run = simulate(config, periods=periods, output_stride=stride, y0=y0)
        t, y, strobe = run.time, run.states, run.strobe_states
        ok, message = run.success, run.message
        flags = run.validity() if ok else []
    else:
        from ..control.closedloop import simulate_controlled

        run = simulate_controlled(config, name, metrics=False)
        t, y, strobe = run.t, run.y[:, :8], run.strobe_y[:, :8]
        ok, message = run.success, run.status.message
        flags = []
        if ok:
            from ..control.common import CL_OUTPUT_NAMES
            from ..validity import check

            # the flags of `ridechaos control`'s window (the last quarter), from the loop's own outputs
            w = t >= t[-1] - 0.25 * (t[-1] - t[0])
            max_abs = {"theta": float(np.max(np.abs(y[w, 1])))}
            for nm in ("suspension_deflection_f", "suspension_deflection_r", "tire_force_f", "tire_force_r",
                       "jounce_stop_force_f", "jounce_stop_force_r", "rebound_stop_force_f", "rebound_stop_force_r"):
                max_abs[nm] = float(np.max(np.abs(run.outputs[w, CL_OUTPUT_NAMES.index(nm)])))
            bilateral = config.nonlinear.tire_contact == "bilateral"
            lift = {}
            for side, s in (("front", "f"), ("rear", "r")):
                n = run.outputs[w, CL_OUTPUT_NAMES.index(f"tire_force_{s}")]
                lift[side] = float(np.mean(n < 0.0 if bilateral else n <= 0.0))
            flags = [f.message for f in check(config, max_abs, lift)]
    wall = time.perf_counter() - t0
    regime, reasons, spec = ("diverged" if not ok else "unresolved"), (message,), (np.empty(0), np.empty(0))
    if ok and strobe.shape[0] >= 32:
        half = strobe[strobe.shape[0] // 2:]
        try:
            c = classify_samples(half)
            regime, reasons = c.label, c.reasons
        except ConfigError as exc:
            regime, reasons = "unresolved", (str(exc),)
        sel = t >= t[-1] - 0.5 * (t[-1] - t[0])
        try:
            s = power_spectrum(t[sel], y[sel, 0])
            spec = (s.frequency_hz, s.psd)
        except ValueError:
            pass
    return Detail(config, name, t, y, strobe, T, regime, tuple(reasons), flags, spec, ok, message, wall, run)


def lyapunov_of(config: Config, *, transient: int = 200, periods: int = 1000) -> tuple[float, float, float]:
    """The largest Lyapunov exponent [1/s] of the passive car of ``config`` and its band (two trajectories, as
    ``ridechaos lyapunov``)."""
    from ..analysis.lyapunov import lyapunov

    r = lyapunov(config, transient_periods=transient, periods=periods)
    if not r.success:
        raise ConfigError(f"lyapunov: {r.message}")
    return float(r.exponents[0]), float(r.band[0][0]), float(r.band[0][1])
