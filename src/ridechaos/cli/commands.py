"""The study commands of the passive car (the control commands are in :mod:`.control`): each parses its
options, calls one API function, and prints or writes the result.
What is decided (the verdicts, the defaults of a study, the estimated output sizes) is decided in the API
(:mod:`ridechaos.control.study`, :mod:`ridechaos.studies`, the analyses), so the report decides the same."""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from ..config import ConfigError
from ..studies.sizes import FIGURE_BYTES, SMALL_BYTES
from .app import app
from .shell import (ConfigOpt, files, JsonOpt, OutOpt, PlotOpt, Progress, SetOpt, checkpoint, command_line, compiling,
                    echo, fail, info, json_out, load, outputs, save, save_netcdf, write)


@app.command("config")
def config_cmd(config: Optional[Path] = ConfigOpt, set_: Optional[List[str]] = SetOpt) -> None:
    """Print the complete configuration (defaults, or FILE with --set applied) as TOML, units as comments.

    Example: ridechaos config > car.toml
    """
    echo(load(config, set_).to_toml())


@app.command("modes")
def modes_cmd(config: Optional[Path] = ConfigOpt, set_: Optional[List[str]] = SetOpt, json_: bool = JsonOpt) -> None:
    """Natural frequencies and mode shapes (the paper's Table 2) and the tangent modes at rest.

    Example: ridechaos modes --json
    """
    from ..analysis.modes import modes

    res = modes(load(config, set_))
    if json_:
        return json_out(res.summary())
    echo(res.text())


@app.command("simulate")
def simulate_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    periods: Optional[int] = typer.Option(None, "--periods", "-n",
                                          help="Run length in forcing periods (periodic roads; default 200)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Run length [s] (any road)."),
    stride: int = typer.Option(1, "--stride", help="Keep every STRIDE-th step of the trajectory."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Simulate the car on its road and write the trajectory (NetCDF), a figure and a summary.

    Example: ridechaos simulate --set road.frequency=2.5 --periods 200 --out run.nc --plot run.png --json
    """
    from ..plots import plot_simulation
    from ..simulation import simulate
    from ..studies.sizes import trajectory_bytes

    cfg = load(config, set_)
    if periods is not None and duration is not None:
        raise ConfigError("--periods/--duration: give one, not both")
    periods = 200 if periods is None and duration is None else periods
    files(out, plot, trajectory_bytes(cfg, periods, duration, stride), ckpt := checkpoint(out))
    res = simulate(cfg, periods=periods, duration=duration, output_stride=stride, checkpoint=ckpt)
    write(res, out, plot, plot_simulation)
    if json_:
        json_out(res.summary())
    else:
        if res.resumed_at_step:
            info(f"resumed from the checkpoint at step {res.resumed_at_step} of {res.status.steps}")
        info(f"{'success' if res.success else 'FAILED'}: {res.message}; {res.status.steps} steps in "
             f"{res.wall_time:.3g} s")
        for name in res.state_names:
            info(f"  max|{name}| over the last quarter = {res.max_abs[name]:.6g}")
        for flag in res.validity():
            info(f"  flagged: {flag}")
    if not res.success:
        raise fail()


@app.command("sweep")
def sweep_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    param: Optional[str] = typer.Option(None, "--param", help="Swept key (default sweep.param = road.frequency)."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure to write (the paper's Figure 2)."),
    json_: bool = JsonOpt,
) -> None:
    """Up/down sweep with continuation: max |x_b|, |theta|, |x_f|, |x_r| per value, jumps (hysteresis), flags.

    Example: ridechaos sweep --set sweep.fmin=1 --set sweep.fmax=6 --set sweep.num=201 --out sweep.nc --plot sweep.png
    """
    from ..analysis.sweep import sweep
    from ..plots import plot_sweep
    from ..studies.sizes import sweep_bytes

    cfg = load(config, set_)
    files(out, plot, sweep_bytes(cfg), ckpt := checkpoint(out))
    with Progress("sweep") as bar:
        res = sweep(cfg, param=param, progress=bar, checkpoint=ckpt)
    write(res, out, plot, plot_sweep)
    if json_:
        return json_out(res.summary())
    echo(res.text())


@app.command("lyapunov")
def lyapunov_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    spectrum: bool = typer.Option(False, "--spectrum", help="All 8 exponents (default: the largest)."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods dropped."),
    periods: int = typer.Option(1000, "--periods", "-n", help="Forcing periods measured."),
    method: str = typer.Option("variational", "--method", help="variational (Benettin QR) or two-trajectory."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file (exponents, running estimate)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the running estimates."),
    json_: bool = JsonOpt,
) -> None:
    """Lyapunov exponents [1/s] from the variational equations, with a 95 % confidence band.

    Example: ridechaos lyapunov --set nonlinear.kf2_cubic=3e5 --set road.frequency=4.2 --spectrum --json
    """
    from ..analysis.lyapunov import lyapunov
    from ..plots import plot_lyapunov
    from ..studies.sizes import lyapunov_bytes

    cfg = load(config, set_)
    files(out, plot, lyapunov_bytes(periods), ckpt := checkpoint(out))
    res = lyapunov(cfg, spectrum=spectrum, transient_periods=transient, periods=periods, method=method,
                   checkpoint=ckpt)
    write(res, out, plot if res.success else None, plot_lyapunov)
    if json_:
        json_out(res.summary())
    else:
        echo(f"Lyapunov exponents [1/s] ({res.method}): {res.message}")
        for i, (lam, (lo, hi)) in enumerate(zip(res.exponents, res.band), 1):
            echo(f"  lambda_{i} = {lam:+.5f}   95 % band [{lo:+.5f}, {hi:+.5f}]")
    if not res.success:
        raise fail()


@app.command("poincare")
def poincare_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    plane: Optional[str] = typer.Option(None, "--plane", help="Crossing plane STATE=LEVEL (e.g. v_b=0); "
                                                               "default: the stroboscopic section."),
    direction: int = typer.Option(1, "--direction", help="+1 upward crossings, -1 downward, 0 both."),
    phase: float = typer.Option(0.0, "--phase", help="Phase of the stroboscopic section [rad]."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods dropped."),
    periods: int = typer.Option(500, "--periods", "-n", help="Forcing periods sampled."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Poincaré section: stroboscopic (once per forcing period) or plane crossings located by root finding.

    Example: ridechaos poincare --set road.frequency=4.2 --plane v_b=0 --direction -1 --plot section.png
    """
    from ..analysis.poincare import poincare
    from ..plots import plot_poincare
    from ..studies.sizes import poincare_bytes

    cfg = load(config, set_)
    if not math.isfinite(phase):
        raise ConfigError(f"--phase: must be finite, got {phase!r}")
    name, level = None, 0.0
    if plane is not None:
        name, sep, text = plane.partition("=")
        if not sep:
            raise ConfigError(f"--plane {plane!r}: expected STATE=LEVEL, e.g. v_b=0")
        try:
            level = float(text)
        except ValueError:
            raise ConfigError(f"--plane {plane!r}: LEVEL must be a number") from None
    files(out, plot, poincare_bytes(periods, plane is not None))
    res = poincare(cfg, plane=name, level=level, direction=direction, phase=phase, transient_periods=transient,
                   periods=periods)
    write(res, out, plot, plot_poincare)
    if json_:
        json_out(res.summary())
    else:
        echo(f"{res.time.size} points on the section {res.description}: {res.message}")
    if not res.success:
        raise fail()


@app.command("bifurcation")
def bifurcation_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    param: Optional[str] = typer.Option(None, "--param", help="Swept key (default sweep.param)."),
    state: str = typer.Option("x_b", "--state", help="State sampled once per forcing period."),
    no_continuation: bool = typer.Option(False, "--no-continuation", help="Start every value from rest."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Bifurcation diagram: stroboscopic samples of a state against a parameter (range from [sweep]).

    Example: ridechaos bifurcation --set sweep.fmin=3.5 --set sweep.fmax=4.6 --set sweep.num=111 --plot bif.png
    """
    from ..analysis.bifurcation import bifurcation
    from ..plots import plot_bifurcation
    from ..studies.sizes import bifurcation_bytes

    cfg = load(config, set_)
    files(out, plot, bifurcation_bytes(cfg))
    with Progress("bifurcation") as bar:
        res = bifurcation(cfg, param=param, state=state, continuation=not no_continuation, progress=bar)
    write(res, out, plot, plot_bifurcation)
    if json_:
        return json_out(res.summary())
    echo(f"{res.values.size} values of {res.param}; periods detected: " + " ".join(str(p) for p in res.period))


@app.command("spectrum")
def spectrum_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    state: str = typer.Option("x_b", "--state", help="State whose spectrum is taken."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods dropped."),
    periods: int = typer.Option(500, "--periods", "-n", help="Forcing periods analysed."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Welch power spectrum of a state and the 0-1 test for chaos of its stroboscopic samples.

    Example: ridechaos spectrum --set road.frequency=4.2 --plot psd.png --json
    """
    from ..analysis.spectrum import spectrum_summary, state_spectrum
    from ..plots import plot_spectrum

    cfg = load(config, set_)
    files(out, plot, SMALL_BYTES)
    spec, z, run = state_spectrum(cfg, state, transient_periods=transient, periods=periods)
    if spec is None:
        raise fail(f"the run failed: {run.message}")
    write(spec, out, None, None)
    if plot is not None:
        save(plot, lambda p: plot_spectrum(spec, p, state=state, zero_one=z))
    summary = spectrum_summary(spec, z, state)
    if json_:
        return json_out(summary)
    echo(f"peaks [Hz]: {', '.join(f'{f:.4g}' for f in spec.peaks_hz[:5])}; broadband fraction "
         f"{spec.broadband_fraction:.3g}; 0-1 test K = {summary['k_01']}")


@app.command("classify")
def classify_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    transient: int = typer.Option(200, "--transient", help="Forcing periods dropped."),
    periods: int = typer.Option(500, "--periods", "-n", help="Forcing periods examined."),
    out: Optional[Path] = OutOpt,
    json_: bool = JsonOpt,
) -> None:
    """Label the regime (periodic-n, quasi-periodic, chaotic, non-physical, diverged) with its evidence.

    Example: ridechaos classify --set nonlinear.kf2_cubic=3e5 --set road.frequency=4.2 --json
    """
    from ..analysis.classify import classify

    cfg = load(config, set_)
    files(out, None, SMALL_BYTES)
    res = classify(cfg, transient_periods=transient, periods=periods)
    write(res, out, None, None)
    if json_:
        return json_out(res.summary())
    echo(f"{res.label} ({', '.join(res.flags)}; the motion itself: {res.dynamics})" if res.flags else f"{res.label}")
    for r in res.reasons:
        echo(f"  - {r}")


@app.command("continue")
def continue_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    param: str = typer.Option("road.frequency", "--param", help="Continued key."),
    start: Optional[float] = typer.Option(None, "--start", help="Start value (default sweep.fmin)."),
    stop: Optional[float] = typer.Option(None, "--stop", help="End value (default sweep.fmax)."),
    k: int = typer.Option(1, "--k", help="Period of the orbits in forcing periods."),
    with_sweep: bool = typer.Option(False, "--with-sweep", help="Draw the up/down sweep under the branch."),
    switch: bool = typer.Option(False, "--switch", help="Also continue the period-2k branch born at the first "
                                                        "period doubling."),
    model: str = typer.Option("halfcar", "--model", help="The plant: halfcar (4 DOF) or fullcar (7 DOF, "
                                                         "[fullcar] keys)."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Pseudo-arclength continuation of period-k orbits, stable and unstable, with folds and period doublings.

    Example: ridechaos continue --param road.frequency --start 3 --stop 5 --plot branch.png --with-sweep --json
    """
    from ..analysis.continuation import continuation_study
    from ..analysis.orbits import RunFailed
    from ..plots import plot_branch

    cfg = load(config, set_)
    from ..analysis.continuation import check_model

    check_model(model)
    files(out, plot, SMALL_BYTES)
    try:
        res = continuation_study(cfg, param=param, start=start, stop=stop, k=k, switch=switch,
                                 with_sweep=with_sweep and plot is not None, model=model)
    except RunFailed as exc:  # flagged, exit 1: the run failed, the input was valid
        if json_:
            json_out({"success": False, "message": str(exc)})
        raise fail(str(exc)) from None
    if out is not None:
        save_netcdf(res.to_dataset(), out)
    if plot is not None:
        save(plot, lambda p: plot_branch(res.branch, p, sweep=res.sweep))
    if json_:
        json_out(res.summary())
    else:
        for br in (b for b in (res.branch, res.switched) if b is not None):
            echo(f"period-{br.k} branch: {br.p.size} points, {br.message}; bifurcations:")
            for b in br.bifurcations:
                echo(f"  {b.kind} at {param} = {b.p:.6g}")
    if not res.success:
        raise fail()


def _range_opt(text: Optional[str], what: str):
    """``LO:HI`` as a (lo, hi) pair of floats, or None."""
    if text is None:
        return None
    lo, sep, hi = text.partition(":")
    try:
        a, b = float(lo), float(hi)
    except ValueError:
        raise ConfigError(f"{what}: expected LO:HI, got {text!r}") from None
    if not sep or not (math.isfinite(a) and math.isfinite(b) and a < b):
        raise ConfigError(f"{what}: expected LO:HI with finite LO < HI, got {text!r}")
    return a, b


def _open_input(path: Path, what: str, zarr: bool = False):
    """An input dataset (NetCDF, or a Zarr map store); a missing or unreadable one is bad input."""
    import xarray as xr

    if not Path(path).exists():
        raise ConfigError(f"{what}: {path} does not exist")
    try:
        return xr.open_zarr(path) if zarr else xr.load_dataset(path)
    except Exception as exc:  # any reader error: the file is not what the option needs
        raise ConfigError(f"{what}: cannot read {path} ({type(exc).__name__})") from None


@app.command("curves")
def curves_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    x: str = typer.Option("road.frequency", "--x", help="First parameter (the key of the 1-parameter branch)."),
    y: str = typer.Option("road.amplitude", "--y", help="Second parameter."),
    start: Optional[float] = typer.Option(None, "--start", help="Start of the branch scanned in --x for the "
                                                               "starting points (default sweep.fmin)."),
    stop: Optional[float] = typer.Option(None, "--stop", help="End of that scan (default sweep.fmax)."),
    from_: Optional[Path] = typer.Option(None, "--from", help="Start from the bifurcations of a `ridechaos "
                                                              "continue --out` file (a branch in --x) instead."),
    kind: Optional[str] = typer.Option(None, "--kind", help="Curves to continue: fold, pd, ns (comma list; "
                                                            "default all three)."),
    controller: Optional[str] = typer.Option(None, "--controller", help="Instead: the stability boundaries of "
                                             "this controller's loop on the passive period-1 orbit (a "
                                             "non-invasive loop: pyragas with tau = T), from a scan of --x."),
    scan_points: int = typer.Option(13, "--scan-points", help="--controller: points of the scan along --x "
                                                              "that finds the boundaries."),
    model: str = typer.Option("halfcar", "--model", help="The plant: halfcar (4 DOF) or fullcar (7 DOF, "
                                                         "[fullcar] keys; not with --controller)."),
    k: int = typer.Option(1, "--k", help="Period of the orbits of the scanned branch in forcing periods."),
    x_range: Optional[str] = typer.Option(None, "--x-range", help="LO:HI of --x the curves stay in "
                                                                  "(default the branch's range)."),
    y_range: Optional[str] = typer.Option(None, "--y-range", help="LO:HI of --y (default 0.5 to 1.5 times "
                                                                  "its configured value)."),
    max_points: int = typer.Option(200, "--max-points", help="Points per curve and direction."),
    over: Optional[Path] = typer.Option(None, "--over", help="Draw the curves over the regime of this "
                                                             "`ridechaos map` store (same two keys)."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Two-parameter curves of fold, period-doubling and Neimark-Sacker points, with cusps, fold-flips, strong
    resonances and generalised period doublings on them.

    The curves start at the bifurcations of a period-k branch in --x (continued here, or read with --from) at
    the configured --y, and are followed both ways in (--x, --y).

    With --controller the curves are where that loop's orbit loses (or gains) stability, with how: a flip or a
    Neimark-Sacker multiplier, and the corners and resonances between.

    Examples: ridechaos curves --x road.frequency --y road.amplitude --start 3.9 --stop 4.6 --kind pd
    --y-range 0.03:0.12 --plot curves.png --json

    ridechaos curves --controller pyragas --x control.pyragas_kv_pitch --y road.frequency --start 0
    --stop 1500 --set road.frequency=4.2 --set control.pyragas_kv_heave=0 --y-range 3.9:4.7 --plot boundary.png
    """
    from ..analysis.curves import branch_from_dataset, curves_study
    from ..analysis.orbits import RunFailed
    from ..plots import plot_curves

    cfg = load(config, set_)
    if max_points < 2:
        raise ConfigError(f"--max-points: must be >= 2, got {max_points}")
    if k < 1:
        raise ConfigError(f"--k: must be >= 1, got {k}")
    xr_, yr_ = _range_opt(x_range, "--x-range"), _range_opt(y_range, "--y-range")
    from ..analysis.continuation import check_model

    check_model(model)
    if controller is not None:
        from ..registry import controller as controller_decl

        controller_decl(controller)
        for given, what in ((kind is not None, "--kind"), (k != 1, "--k"), (from_ is not None, "--from"),
                            (model != "halfcar", "--model")):
            if given:
                raise ConfigError(f"{what}: not with --controller (its curves are the stability boundaries of the "
                                  f"loop on the period-1 orbit)")
        if scan_points < 2:
            raise ConfigError(f"--scan-points: must be >= 2, got {scan_points}")
        if (start is None or stop is None) and xr_ is None:
            raise ConfigError("--start/--stop: give the range of --x to scan (or --x-range)")
    kinds = tuple(s.strip() for s in (kind or "fold,pd,ns").split(",") if s.strip())
    if not kinds:
        raise ConfigError("--kind: give at least one of fold, pd, ns")
    for key, what in ((x, "--x"), (y, "--y")):
        if key not in cfg.as_dict() or isinstance(cfg[key], (str, bool)):
            raise ConfigError(f"{what}: {key!r} is not a numeric configuration key")
    if plot is None and over is not None:
        raise ConfigError("--over: draws on the --plot figure; give --plot too")
    over_ds = None
    if over is not None:
        over_ds = _open_input(over, "--over", zarr=True)
        if "regime" not in over_ds or "x" not in over_ds.coords or "y" not in over_ds.coords or \
                {over_ds["x"].attrs.get("key"), over_ds["y"].attrs.get("key")} != {x, y}:
            raise ConfigError(f"--over: {over} is not a regime map over {x} and {y}")
    branch = None
    if from_ is not None:
        branch = branch_from_dataset(_open_input(from_, "--from"), x)
    files(out, plot, SMALL_BYTES)
    try:
        if controller is not None:
            from ..control.boundary import boundary_study

            res = boundary_study(cfg, controller, x=x, y=y, x_range=xr_, y_range=yr_, start=start, stop=stop,
                                 scan_points=scan_points, max_points=max_points)
        else:
            res = curves_study(cfg, x=x, y=y, x_range=xr_, y_range=yr_, start=start, stop=stop, kinds=kinds, k=k,
                               from_branch=branch, max_points=max_points, model=model)
    except RunFailed as exc:
        if json_:
            json_out({"success": False, "message": str(exc)})
        raise fail(str(exc)) from None
    if out is not None:
        save_netcdf(res.to_dataset(), out)
    if plot is not None:
        save(plot, lambda p: plot_curves(res, p, over=over_ds))
    if json_:
        json_out(res.summary())
    else:
        if not res.starts:
            echo("no stability boundary on the scan of --x" if controller is not None else
                 f"no bifurcation of the kinds {', '.join(kinds)} on the branch to start from")
        for i, c in enumerate(res.curves):
            how = "" if c.critical is None else f" (lost by: {', '.join(sorted(set(c.critical.tolist())))})"
            echo(f"curve {i}: {c.kind}{how}, {c.p.shape[0]} points, {c.message}")
            for q in c.codim2:
                echo(f"  {q.kind} at {x} = {q.p[0]:.6g}, {y} = {q.p[1]:.6g}")
    if not res.success:
        raise fail("no curve was traced" if res.starts else "no starting point")


@app.command("explore")
def explore_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    port: int = typer.Option(5006, "--port", help="Port to listen on."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on (other than 127.0.0.1: anyone "
                                                          "who reaches it can run computations)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Do not open a browser."),
    open_: Optional[Path] = typer.Option(None, "--open", help="Overview from a `ridechaos sweep --out` file or a "
                                                              "`ridechaos map` store instead of a computed one."),
    key: str = typer.Option("road.frequency", "--key", help="Key of the computed overview (one with a slider: "
                                                           "road.frequency, road.amplitude, road.phase, the cubic "
                                                           "stiffnesses and dampings)."),
    start: Optional[float] = typer.Option(None, "--start", help="Overview from this value (default: the frequency's "
                                                               "sweep.fmin, else the slider's start)."),
    stop: Optional[float] = typer.Option(None, "--stop", help="Overview to this value (default sweep.fmax, else the "
                                                             "slider's end)."),
    points: int = typer.Option(120, "--points", help="Values of the computed overview."),
) -> None:
    """A local web app: an orbit diagram to click, the detail of the selected run (time series, phase portrait,
    Poincare section, spectrum, regime, validity, exponent), sliders of the main keys, TOML and NetCDF export.

    Example: ridechaos explore --start 3 --stop 5 --no-browser
    """
    from ..explore.compute import open_overview, overview

    cfg = load(config, set_)
    if not 0 < port < 65536:
        raise ConfigError(f"--port: must be in 1..65535, got {port}")
    if points < 2:
        raise ConfigError(f"--points: must be >= 2, got {points}")
    if cfg.road.kind != "sine":
        raise ConfigError(f"road.kind: the explorer runs the sine road, got {cfg.road.kind!r}")
    from ..explore.app import SLIDERS

    ranges = {k: (lo, hi) for k, _, lo, hi, _ in SLIDERS}
    if key not in ranges:
        raise ConfigError(f"--key: {key!r} has no slider; one of {', '.join(ranges)}")
    if key != "road.frequency":
        start = ranges[key][0] if start is None else start
        stop = ranges[key][1] if stop is None else stop
    ov = open_overview(open_) if open_ is not None else None
    try:
        import panel  # noqa: F401
    except ImportError:
        raise ConfigError("explore: needs panel and bokeh (pip install panel bokeh)") from None
    if host not in ("127.0.0.1", "localhost", "::1"):
        info(f"warning: listening on {host}: anyone who can reach it can run computations on this machine")
    if ov is None:
        info(f"computing the overview (an orbit diagram over {key}) ...")
        ov = overview(cfg, key, start, stop, points)
    from ..explore.app import serve

    serve(cfg, port=port, host=host, show=not no_browser, overview=ov)


@app.command("upo")
def upo_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    max_period: int = typer.Option(2, "--max-period", help="Largest period k (forcing periods)."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods dropped before sampling."),
    periods: int = typer.Option(2000, "--periods", "-n", help="Forcing periods sampled for recurrences."),
    json_: bool = JsonOpt,
) -> None:
    """Unstable periodic orbits (period 1..k) inside a chaotic regime, with their Floquet multipliers.

    Example: ridechaos upo --set road.frequency=4.2 --json
    """
    from ..analysis.orbits import RunFailed, find_upos

    cfg = load(config, set_)
    try:
        orbits = find_upos(cfg, periods_max=max_period, transient_periods=transient, sample_periods=periods)
    except RunFailed as exc:  # flagged, exit 1: the run failed, the input was valid
        if json_:
            json_out({"upos": [], "success": False, "message": str(exc)})
        raise fail(str(exc)) from None
    if json_:
        return json_out({"upos": [o.summary() for o in orbits], "success": True})
    echo(f"{len(orbits)} unstable periodic orbit(s):")
    for o in orbits:
        echo(f"  period {o.k}: residual {o.residual:.2e}, unstable multipliers "
             + ", ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in o.unstable_multipliers))


@app.command("map")
def map_cmd(
    x: str = typer.Option(..., "--x", help="x axis: section.key=START:STOP:COUNT (or a comma list)."),
    y: str = typer.Option(..., "--y", help="y axis: section.key=START:STOP:COUNT (or a comma list)."),
    quantity: str = typer.Option("regime,max_abs_x_b", "--quantity", help="Comma-separated: regime, period, converging, "
                                 "max_abs_x_b, max_abs_theta, max_abs_phi (the roll, --model fullcar), lle (the largest "
                                 "exponent: twice the time), dynamics, validity, "
                                 "stop forces and fractions; ride: a_w, vdv, dlc_f, dlc_r, travel_rms_f, travel_rms_r "
                                 "(one run of ride.duration s per point, any road; a_w with a dlc also draws the "
                                 "comfort / road-holding carpet); with --controller also control_success, "
                                 "force_rms_f, force_rms_r (no lle)."),
    controller: Optional[str] = typer.Option(None, "--controller", help="Map the closed loop of this controller "
                                             "(switched on after --transient periods; a point without its design, e.g. no target orbit: "
                                             "regime no-design)."),
    store: Path = typer.Option(..., "--store", help="Zarr store (a folder); an existing one is resumed."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    periods: int = typer.Option(200, "--periods", help="Forcing periods kept after the transient."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods discarded first."),
    chunk: int = typer.Option(16, "--chunk", help="Chunk side (points): one batched task and one store region."),
    scheduler: str = typer.Option("local", "--scheduler", help="local (in-process, all cores) | processes (a local "
                                  "dask.distributed cluster) | tcp://HOST:PORT (an existing dask scheduler)."),
    model: str = typer.Option("halfcar", "--model", help="The car: halfcar (4 DOF) or fullcar (7 DOF, [fullcar] "
                              "keys; passive, no ride quantities; validity per axle from its worse corner)."),
    mixed_code: bool = typer.Option(False, "--mixed-code", help="Resume a store that another ridechaos (or "
                                    "kernel) computed; the mix is recorded in the store's mixed_code attribute."),
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """A map over two config keys: each chunk of the grid is one batched, all-core ensemble and one region of
    the Zarr store; rerunning with the same store computes only the missing chunks.  With --controller the
    controller is switched on after --transient periods and the map shows where it succeeds.

    Examples: ridechaos map --x road.frequency=1:6:200 --y road.amplitude=0.01:0.1:100 --quantity regime,max_abs_x_b
              --store map.zarr --plot map.png --json;
              ridechaos map --x road.frequency=3:5:40 --y road.amplitude=0.02:0.1:20 --controller pyragas
              --quantity control_success,regime,force_rms_f --store ctl.zarr --plot ctl.png;
              ridechaos map --model fullcar --x road.frequency=1:6:64 --y fullcar.track_phase=0:3.14:16
              --quantity regime,max_abs_phi --store roll.zarr
    """
    import warnings

    from ..studies.maps import check_request, map_store_bytes, map_summary, parameter_map, parse_axis, parse_quantities

    cfg = load(config, set_)
    ax, ay, qs = parse_axis(x, "--x"), parse_axis(y, "--y"), parse_quantities(quantity)
    check_request(qs, controller, periods, chunk, scheduler, x=ax, y=ay, transient=transient, model=model)
    outputs((store, "store", "--store", map_store_bytes(ax, ay, qs)), (plot, "figure", "--plot", FIGURE_BYTES))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        with Progress(f"map {ay.values.size} x {ax.values.size}") as bar:
            ds = parameter_map(cfg, ax, ay, quantities=qs, store=store, chunk=chunk, periods=periods,
                               transient=transient, progress=bar, scheduler=scheduler, controller=controller,
                               command_line=command_line(), model=model, mixed_code=mixed_code)
    info(f"wrote {store}")
    if plot is not None:
        from ..plots import plot_map

        save(plot, lambda p: plot_map(ds, p))
    s = map_summary(ds, qs, controller, store)
    if json_:
        return json_out(s)
    echo(f"map {s['shape'][0]} x {s['shape'][1]} in {store}: "
         + ", ".join(f"{k} {v}" for k, v in s.get("regime_counts", {}).items())
         + (f"; control succeeds at {s['control_success_fraction']:.0%}" if "control_success_fraction" in s else ""))


def _basins_continuation(cfg, param, ax, ay, base, transient, record, cell, box, plot, json_) -> None:
    """`basins --param`: the global continuation of the slice's basins over one key."""
    import warnings

    from ..analysis.basins import CarProblem, _check_runs, continue_basins
    from ..analysis.orbits import find_periodic_orbit
    from ..plots import plot_basin_continuation
    from ..studies.maps import parse_axis

    pa = parse_axis(param, "--param")
    _check_runs(transient, record)
    if base != "rest":
        raise ConfigError("--base: a continuation starts every slice at rest (--base orbit is for one slice)")
    outputs((plot, "figure", "--plot", FIGURE_BYTES))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        with Progress(f"basins over {pa.key}") as bar:
            res = continue_basins(lambda v: CarProblem(cfg.replace({pa.key: float(v)})), pa.key, pa.values, ax, ay,
                                  transient=transient, record=record, cell=cell, box=box, progress=bar)
    if plot is not None:
        save(plot, lambda p: plot_basin_continuation(res, p))
    if json_:
        return json_out(res)
    for t in res["attractors"]:
        echo(f"attractor {t['id']}: " + ", ".join(f"{v:g}: {f:.3f}" for v, f in zip(res["values"], t["fraction"])))


@app.command("basins")
def basins_cmd(
    x: str = typer.Option("x_b=-0.3:0.3:64", "--x", help="x axis of the slice: STATE=START:STOP:COUNT (x_b, theta, "
                                                        "x_f, x_r [m, rad], v_b, omega, v_f, v_r [m/s, rad/s]) or "
                                                        "phase=START:STOP:COUNT (the road phase at the start [rad])."),
    y: str = typer.Option("v_b=-3:3:64", "--y", help="y axis of the slice, as --x."),
    store: Optional[Path] = typer.Option(None, "--store", help="Zarr store of the members' runs (a folder); an "
                                                               "existing one is resumed.  Needed unless --param."),
    param: Optional[str] = typer.Option(None, "--param", help="Global continuation instead: section.key=START:STOP:"
                                                              "COUNT, the slice at each value (in-process), the "
                                                              "attractors matched between values, their fractions."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    base: str = typer.Option("rest", "--base", help="The other states: rest (the static equilibrium) or orbit "
                                                    "(the period-1 orbit from rest, at each member's start phase)."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods before the recorded ones."),
    record: int = typer.Option(32, "--record", help="Recorded forcing periods (>= 16)."),
    chunk: int = typer.Option(32, "--chunk", help="Chunk side (points): one batched task and one store region."),
    scheduler: str = typer.Option("local", "--scheduler", help="local | processes | tcp://HOST:PORT (as map)."),
    cell: float = typer.Option(0.02, "--cell", help="Recurrence resolution, in units of each state's spread."),
    box: int = typer.Option(5, "--box", help="Box side (grid points) of the basin entropy."),
    stability_samples: int = typer.Option(0, "--stability-samples", help="Also basin stability from this many "
                                                                         "random starts in the slice."),
    margin: bool = typer.Option(False, "--margin", help="Also the disturbance margin of the small periodic orbit."),
    direction: str = typer.Option("x_f", "--direction", help="State the margin's perturbation moves (x_f: a bump "
                                                             "lifting the front wheel)."),
    margin_phases: int = typer.Option(8, "--margin-phases", help="Road phases of the margin."),
    margin_max: float = typer.Option(0.1, "--margin-max", help="Largest perturbation tried [state units]."),
    mixed_code: bool = typer.Option(False, "--mixed-code", help="Resume a store that another ridechaos computed "
                                    "(recorded in its mixed_code attribute)."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Basins of attraction on a 2-D slice of initial states: the attractors (by recurrence on the stroboscopic
    map), each one's regime and basin fraction, basin and boundary entropy, and optionally basin stability and
    the disturbance margin of the small orbit.

    Examples: ridechaos basins --set road.frequency=3.9 --x x_b=-0.3:0.3:64 --y v_b=-3:3:64 --store b.zarr
              --margin --plot basins.png --json;
              ridechaos basins --x x_b=-0.3:0.3:24 --y v_b=-3:3:24 --param road.frequency=3.6:4.2:7 --plot frac.png
    """
    import warnings

    from ..models.halfcar import STATE_NAMES
    from ..plots import plot_basins
    from ..studies.basins import basins_study, parse_slice_axis

    cfg = load(config, set_)
    ax, ay = parse_slice_axis(x, STATE_NAMES, "--x"), parse_slice_axis(y, STATE_NAMES, "--y")
    if not (cell > 0 and math.isfinite(cell)):
        raise ConfigError(f"--cell: must be > 0, got {cell!r}")
    if scheduler not in ("local", "processes") and not scheduler.startswith("tcp://"):
        raise ConfigError(f"--scheduler: expected local, processes or tcp://HOST:PORT, got {scheduler!r}")
    if direction not in STATE_NAMES:
        raise ConfigError(f"--direction: expected one of {', '.join(STATE_NAMES)}, got {direction!r}")
    if margin and (margin_phases < 1 or not (margin_max > 0 and math.isfinite(margin_max))):
        raise ConfigError("--margin-phases >= 1 and --margin-max > 0 are needed")
    n = ax.values.size * ay.values.size
    if ax.name == ay.name:
        raise ConfigError("--x/--y: give two different slice axes")
    box = min(box, ax.values.size, ay.values.size) if box >= 2 else box
    if box < 2:
        raise ConfigError(f"--box: must be >= 2 and the slice at least 2 x 2, got {box}")
    if stability_samples < 0:
        raise ConfigError(f"--stability-samples: must be >= 0, got {stability_samples}")
    if param is not None:
        unused = [o for o, v in (("--store", store), ("--out", out), ("--margin", margin or None),
                                 ("--stability-samples", stability_samples or None),
                                 ("--scheduler", None if scheduler == "local" else scheduler)) if v is not None]
        if unused:
            raise ConfigError(f"--param: a continuation runs in-process and writes --plot/--json only; drop "
                              f"{', '.join(unused)}")
        return _basins_continuation(cfg, param, ax, ay, base, transient, record, cell, box, plot, json_)
    if store is None:
        raise ConfigError("--store: give the store of the slice's runs (a folder), or --param for a continuation")
    outputs((store, "store", "--store", n * (record * 8 + 40) * 8.0), (out, "netcdf", "--out", SMALL_BYTES + 2.0 * n),
            (plot, "figure", "--plot", FIGURE_BYTES))
    mg = dict(direction=direction, phases=margin_phases, h_max=margin_max) if margin else None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        with Progress(f"basins {ay.values.size} x {ax.values.size}") as bar:
            res = basins_study(cfg, ax, ay, store=store, chunk=chunk, transient=transient, record=record, base=base,
                               scheduler=scheduler, progress=bar, box=box, cell=cell,
                               stability_samples=stability_samples, margin=mg, command_line=command_line(),
                               mixed_code=mixed_code)
    info(f"wrote {store}")
    if out is not None:
        save_netcdf(res.to_dataset(), out)
    if plot is not None:
        save(plot, lambda p: plot_basins(res, p))
    if json_:
        return json_out(res.summary())
    for k, v in res.fractions().items():
        echo(f"attractor {k} ({v['regime']}): basin fraction {v['fraction']:.4f} +- {v['se']:.4f}")
    e = res.entropy
    echo(f"basin entropy {e['basin_entropy']:.4f} +- {e['basin_entropy_se']:.4f}, boundary entropy "
         f"{e['boundary_entropy']:.4f} +- {e['boundary_entropy_se']:.4f}"
         + (" (> ln 2: a fractal boundary)" if e.get("fractal_boundary") else ""))
    if res.margin is not None and "skipped" in res.margin:
        echo(f"disturbance margin: {res.margin['skipped']}")
    elif res.margin is not None:
        m = res.margin["margin"]
        echo(f"disturbance margin along {direction}: " + ", ".join(
            f"{ph:.2f} rad: {v:.4g}" if np.isfinite(v) else f"{ph:.2f} rad: > {margin_max:g}"
            for ph, v in zip(res.margin["phase"], m)))


@app.command("ride")
def ride_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    speeds_kmh: str = typer.Option("20:140:13", "--speeds-kmh", help="Speeds START:STOP:COUNT [km/h]."),
    realisations: int = typer.Option(1, "--realisations", help="Road realisations per speed (iso8608: seeds "
                                     "road.seed, road.seed + 1, ...)."),
    duration: float = typer.Option(60.0, "--duration", help="Seconds of road per run."),
    transient: float = typer.Option(10.0, "--transient", help="Seconds discarded at the start of each run (the "
                                    "car's and the weighting filters' start-up; >= 8 s for the peaks of 1 Hz motion)."),
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure: a_w, VDV, DLC and travel against speed."),
    json_: bool = JsonOpt,
) -> None:
    """Ride against speed: ISO 2631-1 comfort (a_w, VDV, comfort reaction), road holding (dynamic load
    coefficients) and suspension travel, on an ISO 8608 road (several seeded realisations, 95 % bands) or a
    wavelength road.

    Example: ridechaos ride --set road.kind=iso8608 --set road.iso_class=C --speeds-kmh 20:140:13 --realisations 8 --plot ride.png --json
    """
    from ..analysis.ride import ride
    from ..plots import plot_ride
    from ..roads import KMH
    from ..studies.maps import parse_range
    from ..studies.sizes import ride_bytes

    cfg = load(config, set_)
    speeds = parse_range(speeds_kmh, "--speeds-kmh")
    files(out, plot, ride_bytes(speeds.size, max(realisations, 1)))
    with Progress("ride") as bar:
        res = ride(cfg, speeds * KMH, realisations=realisations, duration=duration, transient=transient,
                   progress=bar)
    write(res, out, plot, plot_ride)
    if json_:
        json_out(res.summary())
    else:
        echo(res.text())
    if res.failed.any():
        info(f"{int(res.failed.sum())} of {res.failed.size} runs failed: {res.messages[0]}")
        raise fail()


@app.command("reproduce")
def reproduce_cmd(
    out: Path = typer.Option(Path("report"), "--out", "-o", help="Output folder."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    quick: bool = typer.Option(False, "--quick", help="Coarser grids and fewer periods (about a minute)."),
    cache: bool = typer.Option(True, "--cache/--no-cache", help="Reuse the stages whose inputs did not change "
                               "(keyed by the configuration hash, the plan and the package version)."),
    json_: bool = JsonOpt,
) -> None:
    """Reproduce the paper's whole study as one report: OUT/index.html (self-contained, opens offline) with the
    figures (PNG, SVG), tables (CSV) and data (NetCDF, Zarr) behind it, and a "Paper vs ridechaos" table.

    Examples: ridechaos reproduce --out report/;  ridechaos reproduce --quick --out quick/ --json
    """
    from ..report import estimated_report_bytes, reproduce

    cfg = load(config, set_)
    outputs((out, "folder", "--out", estimated_report_bytes(quick)))
    compiling("the kernels of the study")
    summary = reproduce(cfg, out, quick=quick, log=info, use_cache=cache, command_line=command_line())
    if json_:
        json_out({k: summary[k] for k in ("success", "claims", "timing")} | {"out": str(out)})
    if not summary["success"]:
        raise fail()
