"""The ``ridechaos`` command: parse, call one API function, print or write.

Exit codes: 0 success, 1 the run failed (diverged, non-finite), 2 bad input.
Heavy modules (the compiled core, xarray, matplotlib) are imported inside the commands so
that ``ridechaos --help`` stays fast.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ._version import __version__
from . import registry
from .config import ConfigError, load_config
from .outputs import OutputFailed

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

app = typer.Typer(
    name="ridechaos",
    help="Nonlinear vehicle ride dynamics: half-car simulation, jumps, chaos, and delayed-feedback chaos control.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

_state = {"quiet": False}

ConfigOpt = typer.Option(None, "--config", "-c", help="TOML configuration file (see `ridechaos config`).")
SetOpt = typer.Option(None, "--set", "-s", help="Override one key: section.key=value (repeatable).")
JsonOpt = typer.Option(False, "--json", help="Print a JSON summary on stdout.")


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"ridechaos {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version and exit."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print only errors and --json output."),
) -> None:
    _state["quiet"] = quiet


def _info(msg: str) -> None:
    if not _state["quiet"]:
        typer.echo(msg, err=True)


#: Compile seconds of a command's kernels in an empty cache on the reference 2-core machine
#: (benchmarks/bench_compile.py, 2026-12-17; docs/performance.md), for the "compiling ..." notice.
_COMPILE_ESTIMATE_S = {"simulate": 5, "sweep": 5, "lyapunov": 10, "poincare": 8, "bifurcation": 5,
                       "spectrum": 5, "classify": 15, "upo": 10, "continue": 10, "control": 15,
                       "stability": 20, "robustness": 40, "map": 10, "reproduce": 110, "ride": 20}
#: The registered controllers (their files' declarations: no compiler is loaded to list them).
_CONTROLLERS = " | ".join(registry.controllers())


def _compiling(what: str, seconds: float | None = None) -> None:
    """Name what the command is about to compile (shown only if numba has to compile it)."""
    _state["compiling"] = (what, seconds)


class _CompileNotice:
    """Says on stderr, once per thing compiled, that the kernels are being compiled (first run only), with a
    rich spinner on a terminal; silent with --quiet and when everything comes from the cache."""

    def __init__(self, argv: list[str]):
        self.command = next((a for a in argv if not a.startswith("-")), "")
        self.help = "--help" in argv
        self.said: set[str] = set()
        self.status = None
        self.watch = None

    def __enter__(self):
        _state.pop("compiling", None)  # named afresh by each command (main may run several in one process)
        if self.command in _COMPILE_ESTIMATE_S and not self.help:
            from ._cache import watch_compilation

            self.watch = watch_compilation(self._start, self._end)
            self.watch.__enter__()
        return self

    def __exit__(self, *exc):
        self._end(0.0)
        if self.watch is not None:
            self.watch.__exit__(*exc)

    def _start(self) -> None:
        if _state["quiet"]:
            return
        what, seconds = _state.get("compiling") or (f"the kernels of `ridechaos {self.command}`", None)
        seconds = _COMPILE_ESTIMATE_S.get(self.command) if seconds is None else seconds
        if what not in self.said:
            self.said.add(what)
            about = f", about {seconds:.0f} s" if seconds and seconds < 120 else (
                f", about {seconds / 60:.0f} min" if seconds else "")
            from ._cache import cache_root

            typer.echo(f"compiling {what} (first run only{about}; kept in {cache_root()})", err=True)
        if sys.stderr.isatty() and not _state.get("live") and self.status is None:
            from rich.console import Console
            from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

            self.status = Progress(SpinnerColumn(), TextColumn("compiling"), TimeElapsedColumn(),
                                   console=Console(stderr=True), transient=True)
            self.status.add_task("compiling", total=None)
            self.status.start()

    def _end(self, seconds: float) -> None:
        if self.status is not None:
            self.status.stop()
            self.status = None


def _command_line() -> list[str]:
    """The command line of this invocation (recorded in every output)."""
    return ["ridechaos"] + list(_state.get("argv", sys.argv[1:]))


def _load(config: Optional[Path], sets: Optional[List[str]], defaults=None):
    cfg = load_config(config, sets or [], defaults=defaults)
    _state["config"] = cfg  # recorded in every file the command writes (provenance)
    return cfg


def _json_out(obj) -> None:
    typer.echo(json.dumps(obj, indent=2, allow_nan=False, default=float))


def _outputs(*targets) -> None:
    """Check before the work that every output can be written: ``(path or None, kind, option, bytes)`` each
    (:func:`ridechaos.outputs.check_outputs`; a problem is bad input, exit 2)."""
    from .outputs import Target, check_outputs

    check_outputs([Target(Path(p), k, o, n) for p, k, o, n in targets if p is not None])


def _save(path, write, what: str = "") -> None:
    """Write one finished output; a failure keeps the result in a recovery file and makes the exit code 1
    (:func:`ridechaos.outputs.save_output`)."""
    from .outputs import save_output

    got = save_output(Path(path), write, what)
    if got is not None and Path(got) == Path(path):
        _info(f"wrote {path}")


def _save_netcdf(dataset, path) -> None:
    from .io import write_netcdf

    _save(path, lambda p: write_netcdf(dataset, p, command_line=_command_line(), config=_state.get("config")))


def _write(res, out, plot, plotter) -> None:
    if out is not None:
        _save_netcdf(res.to_dataset(), out)
    if plot is not None:
        _save(plot, lambda p: plotter(res, p))


#: estimated sizes [bytes] of the small outputs, for the free-space check (a figure, a summary file)
FIGURE_BYTES = 1 << 20
SMALL_BYTES = 64 << 10


def _checkpoint_path(out: Path) -> Path:
    from ._checkpoint import checkpoint_path

    return checkpoint_path(out)


def _trajectory_bytes(cfg, periods, duration, stride: int) -> float:
    """Estimated size [bytes] of a simulation's NetCDF file: time, 8 states and 8 outputs per kept step."""
    import math

    from .models.halfcar import HalfCar
    from .simulation import step_size

    period = HalfCar.from_config(cfg).road.period
    if periods is not None and period is not None:
        duration = periods * period
    if duration is None or not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        return SMALL_BYTES  # simulate() names the problem
    h = step_size(cfg, period)
    return (duration / h / max(int(stride), 1) + 1) * 17 * 8 + SMALL_BYTES


def _finite(obj):
    from .io import finite_json

    return finite_json(obj)


@app.command("config")
def config_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Print the complete configuration (defaults, or FILE with --set applied) as TOML, units as comments.

    Example: ridechaos config > car.toml
    """
    typer.echo(_load(config, set_).to_toml())


@app.command("modes")
def modes_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    json_: bool = JsonOpt,
) -> None:
    """Natural frequencies and mode shapes (the paper's Table 2) and the tangent modes at rest.

    Example: ridechaos modes --json
    """
    cfg = _load(config, set_)
    from .analysis.modes import PAPER_TABLE2_HZ, REF10_TABLE2_HZ, modes

    res = modes(cfg)
    if json_:
        _json_out(_finite(res.summary()))
        return
    typer.echo("Natural frequencies of the linear part, ([K] - w^2 [M]) = 0  [Hz]")
    typer.echo(f"{'mode':<18}{'ridechaos':>11}{'paper':>9}{'ref [10]':>10}")
    for name, f, p, r in zip(res.mode_names, res.natural_frequencies_hz, PAPER_TABLE2_HZ, REF10_TABLE2_HZ):
        typer.echo(f"{name:<18}{f:>11.4f}{p:>9.4f}{r:>10.2f}")
    from .models.halfcar import static_equilibrium

    st = static_equilibrium(cfg)
    typer.echo("\nStatic equilibrium (deflections from the unloaded length, compression negative)")
    typer.echo(f"  suspension  front {st.suspension_deflection_f * 1e3:9.3f} mm   rear {st.suspension_deflection_r * 1e3:9.3f} mm")
    typer.echo(f"  tire        front {st.tire_deflection_f * 1e3:9.3f} mm   rear {st.tire_deflection_r * 1e3:9.3f} mm")
    typer.echo("\nTangent modes at the static equilibrium (cubic terms and dampers included)")
    typer.echo(f"{'f_n [Hz]':>10}{'f_d [Hz]':>10}{'zeta':>9}")
    for fn, fd, z in zip(res.tangent_frequencies_hz, res.tangent_damped_frequencies_hz, res.tangent_damping_ratios):
        typer.echo(f"{fn:>10.4f}{fd:>10.4f}{z:>9.4f}")


@app.command("simulate")
def simulate_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    periods: Optional[int] = typer.Option(None, "--periods", "-n",
                                          help="Run length in forcing periods (periodic roads; default 200)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Run length [s] (any road)."),
    stride: int = typer.Option(1, "--stride", help="Keep every STRIDE-th step of the trajectory."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file to write."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure to write (png/svg/pdf)."),
    json_: bool = JsonOpt,
) -> None:
    """Simulate the car on its road and write the trajectory (NetCDF), a figure and a summary.

    Example: ridechaos simulate --set road.frequency=2.5 --periods 200 --out run.nc --plot run.png --json
    """
    cfg = _load(config, set_)
    if periods is None and duration is None:
        periods = 200
    if periods is not None and duration is not None:
        raise ConfigError("--periods/--duration: give one, not both")
    from .simulation import simulate

    from .plots import plot_simulation

    # with --out, a checkpoint beside it lets an interrupted run resume where it stopped
    ckpt = str(_checkpoint_path(out)) if out is not None else None
    traj = _trajectory_bytes(cfg, periods, duration, stride)
    _outputs((out, "netcdf", "--out", traj), (ckpt, "checkpoint", "--out", 0), (plot, "figure", "--plot", FIGURE_BYTES))
    res = simulate(cfg, periods=periods, duration=duration, output_stride=stride, checkpoint=ckpt)
    _write(res, out, plot, plot_simulation)
    if json_:
        _json_out(_finite(res.summary()))
    else:
        if res.resumed_at_step:
            _info(f"resumed from the checkpoint at step {res.resumed_at_step} of {res.status.steps}")
        _info(f"{'success' if res.success else 'FAILED'}: {res.message}; {res.status.steps} steps in "
              f"{res.wall_time:.3g} s")
        for name in res.state_names:
            _info(f"  max|{name}| over the last quarter = {res.max_abs[name]:.6g}")
        for flag in res.validity():
            _info(f"  flagged: {flag}")
    if not res.success:
        raise typer.Exit(EXIT_FAILED)


class _Progress:
    """A rich progress bar on stderr (silent with --quiet)."""

    def __init__(self, description: str):
        self.description = description
        self.bar = None
        self.task = None

    def __enter__(self):
        if not _state["quiet"]:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            self.bar = Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                                TimeRemainingColumn(), console=Console(stderr=True), transient=True)
            self.bar.__enter__()
            _state["live"] = True
            self.task = self.bar.add_task(self.description, total=None)
        return self

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=done, total=total)

    def __exit__(self, *exc):
        if self.bar is not None:
            _state["live"] = False
            self.bar.__exit__(*exc)


OutOpt = typer.Option(None, "--out", "-o", help="NetCDF file to write.")
PlotOpt = typer.Option(None, "--plot", help="Figure to write (png/svg/pdf).")


@app.command("sweep")
def sweep_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    param: Optional[str] = typer.Option(None, "--param", help="Swept key (default sweep.param = road.frequency)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file to write."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure to write (the paper's Figure 2)."),
    json_: bool = JsonOpt,
) -> None:
    """Up/down sweep with continuation: max |x_b|, |theta|, |x_f|, |x_r| per value, jumps (hysteresis), flags.

    Example: ridechaos sweep --set sweep.fmin=1 --set sweep.fmax=6 --set sweep.num=201 --out sweep.nc --plot sweep.png
    """
    cfg = _load(config, set_)
    from .analysis.sweep import sweep

    from .plots import plot_sweep

    # with --out, a checkpoint beside it lets an interrupted sweep resume where it stopped
    ckpt = str(_checkpoint_path(out)) if out is not None else None
    size = 2 * cfg.sweep.num * (cfg.sweep.record_periods + 8) * 8 * 8 + SMALL_BYTES
    _outputs((out, "netcdf", "--out", size), (ckpt, "checkpoint", "--out", 0), (plot, "figure", "--plot", FIGURE_BYTES))
    with _Progress("sweep") as bar:
        res = sweep(cfg, param=param, progress=bar, checkpoint=ckpt)
    _write(res, out, plot, plot_sweep)
    if json_:
        _json_out(_finite(res.summary()))
        return
    typer.echo(f"{len(res.jumps)} hysteresis interval(s) of {res.param}:")
    for j in res.jumps:
        up, dn = j.jumps_up["x_b"], j.jumps_down["x_b"]
        flag = "  [flagged non-physical]" if j.flagged else ""
        typer.echo(f"  [{j.f_low:.6g}, {j.f_high:.6g}]  up jump of max|x_b| {up[2]:+.4g} m at {up[0]:.6g}-{up[1]:.6g},"
                   f"  down jump {dn[2]:+.4g} m at {dn[0]:.6g}-{dn[1]:.6g}{flag}")
    n_flag = int((res.nonphysical | res.diverged).sum())
    if n_flag:
        typer.echo(f"{n_flag} of {2 * res.values.size} runs flagged (non-physical or diverged): see flag_reason in the output")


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
    cfg = _load(config, set_)
    from .analysis.lyapunov import lyapunov

    from .plots import plot_lyapunov

    # with --out, a checkpoint beside it lets an interrupted run resume where it stopped
    ckpt = str(_checkpoint_path(out)) if out is not None else None
    _outputs((out, "netcdf", "--out", SMALL_BYTES + periods * 8 * 8), (ckpt, "checkpoint", "--out", 0),
             (plot, "figure", "--plot", FIGURE_BYTES))
    res = lyapunov(cfg, spectrum=spectrum, transient_periods=transient, periods=periods, method=method,
                   checkpoint=ckpt)
    _write(res, out, plot if res.success else None, plot_lyapunov)
    if json_:
        _json_out(_finite(res.summary()))
    else:
        typer.echo(f"Lyapunov exponents [1/s] ({res.method}): {res.message}")
        for i, (lam, (lo, hi)) in enumerate(zip(res.exponents, res.band), 1):
            typer.echo(f"  lambda_{i} = {lam:+.5f}   95 % band [{lo:+.5f}, {hi:+.5f}]")
    if not res.success:
        raise typer.Exit(EXIT_FAILED)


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
    cfg = _load(config, set_)
    from .analysis.poincare import poincare
    from .plots import plot_poincare

    name, level = None, 0.0
    if not math.isfinite(phase):
        raise ConfigError(f"--phase: must be finite, got {phase!r}")
    if plane is not None:
        if "=" not in plane:
            raise ConfigError(f"--plane {plane!r}: expected STATE=LEVEL, e.g. v_b=0")
        name, text = plane.split("=", 1)
        try:
            level = float(text)
        except ValueError:
            raise ConfigError(f"--plane {plane!r}: LEVEL must be a number") from None
    _outputs((out, "netcdf", "--out", SMALL_BYTES + periods * 17 * 8 * (4 if plane else 1)),
             (plot, "figure", "--plot", FIGURE_BYTES))
    res = poincare(cfg, plane=name, level=level, direction=direction, phase=phase, transient_periods=transient,
                   periods=periods)
    _write(res, out, plot, plot_poincare)
    if json_:
        _json_out(_finite(res.summary()))
    else:
        typer.echo(f"{res.time.size} points on the section {res.description}: {res.message}")
    if not res.success:
        raise typer.Exit(EXIT_FAILED)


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
    cfg = _load(config, set_)
    from .analysis.bifurcation import bifurcation
    from .plots import plot_bifurcation

    _outputs((out, "netcdf", "--out", SMALL_BYTES + cfg.sweep.num * (cfg.sweep.record_periods + 8) * 8),
             (plot, "figure", "--plot", FIGURE_BYTES))
    with _Progress("bifurcation") as bar:
        res = bifurcation(cfg, param=param, state=state, continuation=not no_continuation, progress=bar)
    _write(res, out, plot, plot_bifurcation)
    if json_:
        _json_out(_finite(res.summary()))
    else:
        typer.echo(f"{res.values.size} values of {res.param}; periods detected: "
                   + " ".join(str(p) for p in res.period))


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
    cfg = _load(config, set_)
    from .analysis.spectrum import state_spectrum
    from .plots import plot_spectrum

    _outputs((out, "netcdf", "--out", SMALL_BYTES), (plot, "figure", "--plot", FIGURE_BYTES))
    spec, z, run = state_spectrum(cfg, state, transient_periods=transient, periods=periods)
    if spec is None:
        typer.echo(f"error: the run failed: {run.message}", err=True)
        raise typer.Exit(EXIT_FAILED)
    _write(spec, out, None, None)
    if plot is not None:
        _save(plot, lambda p: plot_spectrum(spec, p, state=state, zero_one=z))
    summary = {"state": state, "peaks_hz": [float(f) for f in spec.peaks_hz],
               "broadband_fraction": float(spec.broadband_fraction), "k_01": float(z.k) if z.success else None,
               "success": bool(spec.success and z.success), "message": f"{spec.message}; {z.message}"}
    if json_:
        _json_out(_finite(summary))
    else:
        typer.echo(f"peaks [Hz]: {', '.join(f'{f:.4g}' for f in spec.peaks_hz[:5])}; broadband fraction "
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
    cfg = _load(config, set_)
    from .analysis.classify import classify

    _outputs((out, "netcdf", "--out", SMALL_BYTES))
    res = classify(cfg, transient_periods=transient, periods=periods)
    _write(res, out, None, None)
    if json_:
        _json_out(_finite(res.summary()))
    else:
        typer.echo(f"{res.label} ({', '.join(res.flags)}; the motion itself: {res.dynamics})" if res.flags
                   else f"{res.label}")
        for r in res.reasons:
            typer.echo(f"  - {r}")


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
    out: Optional[Path] = OutOpt,
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """Pseudo-arclength continuation of period-k orbits, stable and unstable, with folds and period doublings.

    Example: ridechaos continue --param road.frequency --start 3 --stop 5 --plot branch.png --with-sweep --json
    """
    cfg = _load(config, set_)
    from .analysis.continuation import continue_orbits
    from .analysis.orbits import RunFailed

    if k < 1:
        raise ConfigError(f"--k: must be >= 1, got {k!r}")
    for name, v in (("--start", start), ("--stop", stop)):
        if v is not None and not math.isfinite(v):
            raise ConfigError(f"{name}: must be finite, got {v!r}")
    lo = cfg.sweep.fmin if start is None else start
    hi = cfg.sweep.fmax if stop is None else stop
    if lo == hi:
        raise ConfigError(f"--start/--stop: the range is empty (both {lo!r}); give two different values")
    _outputs((out, "netcdf", "--out", SMALL_BYTES), (plot, "figure", "--plot", FIGURE_BYTES))
    try:
        br = continue_orbits(cfg, param=param, start=start, stop=stop, k=k)
    except RunFailed as exc:  # flagged, exit 1: the run failed, the input was valid
        if json_:
            _json_out({"success": False, "message": str(exc)})
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    doubled = None
    pds = [b for b in br.bifurcations if b.kind == "period-doubling"]
    if switch and pds:
        from .analysis.continuation import car_builder, switch_period_doubling

        lo, hi = sorted((br.p.min(), br.p.max()))
        doubled = switch_period_doubling(car_builder(cfg, param), br, pds[0],
                                         steps_per_period=cfg.solver.steps_per_period, p_min=lo, p_max=hi)
    sw = None
    if plot is not None and with_sweep:
        from .analysis.sweep import sweep

        lo, hi = sorted((br.p.min(), br.p.max()))
        sw = sweep(cfg.replace({"sweep.fmin": float(lo), "sweep.fmax": float(hi)}), param=param)
    if out is not None:
        _save_netcdf(br.to_dataset(), out)
    if plot is not None:
        from .plots import plot_branch

        _save(plot, lambda p: plot_branch(br, p, sweep=sw))
    if json_:
        summary = br.summary()
        if doubled is not None:
            summary["switched"] = doubled.summary()
        _json_out(_finite(summary))
    else:
        typer.echo(f"{br.p.size} points, {br.message}; bifurcations:")
        for b in br.bifurcations:
            typer.echo(f"  {b.kind} at {param} = {b.p:.6g}")
        if doubled is not None:
            typer.echo(f"period-{doubled.k} branch from the doubling: {doubled.p.size} points, {doubled.message}")
            for b in doubled.bifurcations:
                typer.echo(f"  {b.kind} at {param} = {b.p:.6g}")
    if not br.success:
        raise typer.Exit(EXIT_FAILED)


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
    cfg = _load(config, set_)
    from .analysis.orbits import RunFailed, find_upos

    if max_period < 1 or transient < 0 or periods < 10:
        raise ConfigError("--max-period/--transient/--periods: need k >= 1, transient >= 0, periods >= 10")
    try:
        orbits = find_upos(cfg, periods_max=max_period, transient_periods=transient, sample_periods=periods)
    except RunFailed as exc:  # flagged, exit 1: the run failed, the input was valid
        if json_:
            _json_out({"upos": [], "success": False, "message": str(exc)})
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    if json_:
        _json_out(_finite({"upos": [o.summary() for o in orbits], "success": True}))
        return
    typer.echo(f"{len(orbits)} unstable periodic orbit(s):")
    for o in orbits:
        mu = o.unstable_multipliers
        typer.echo(f"  period {o.k}: residual {o.residual:.2e}, unstable multipliers "
                   + ", ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in mu))


#: The default chaotic case of ``ridechaos control`` when neither --config nor --set gives the frequency [Hz].
METRIC_TABLE_KEYS = ("settling_time_s", "settling_time_orbit_s", "overshoot", "force_rms_n", "force_peak_n",
                     "sws_peak_m", "power_paper_eq14_w", "power_eq14_velocity_w", "mechanical_power_mean_w", "energy_j", "chattering_index_n2",
                     "iso2631_wk_rms_m_s2", "dynamic_tire_load_rms", "liftoff_fraction", "largest_lyapunov_exponent",
                     "chaos_removed")


def _control_config(config, set_):
    from .control.study import CONTROL_DEFAULTS

    return _load(config, set_, defaults=CONTROL_DEFAULTS)


def _flat_metrics(m: dict) -> dict:
    row = {}
    for k in METRIC_TABLE_KEYS:
        v = m.get(k)
        if isinstance(v, dict):
            for side, x in v.items():
                row[f"{k}_{side}"] = x
        else:
            row[k] = v
    # the metrics of this row that are undefined (nan), named: their reasons are in the JSON and the NetCDF
    row["undefined"] = "; ".join(k for k in m.get("undefined", {}) if k.split(".")[0] in METRIC_TABLE_KEYS)
    return row


def _write_table(rows: list, stem: Path) -> None:
    import csv

    from .io import atomic_path

    keys = list(rows[0].keys())

    def csv_file(path):
        with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)

    def fmt(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]

    def md_file(path):
        with atomic_path(path) as tmp:
            Path(tmp).write_text("\n".join(lines) + "\n")

    _save(stem.with_suffix(".csv"), csv_file)
    _save(stem.with_suffix(".md"), md_file)


@app.command("control")
def control_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: Optional[str] = typer.Option(None, "--controller", help=f"{_CONTROLLERS} (default: control.kind)."),
    compare: Optional[str] = typer.Option(None, "--compare", help="Comma-separated controllers run on the same "
                                          "case; writes the metrics table (CSV, Markdown) and Figures 4-6."),
    lle: bool = typer.Option(True, "--lle/--no-lle", help="Estimate the closed loop's largest Lyapunov exponent "
                             "(two trajectories; about 2x the run's time). chaos_removed needs it < 0."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file (with --compare: a folder)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure (PNG/SVG/PDF by suffix)."),
    json_: bool = JsonOpt,
) -> None:
    """Chaos control on the active suspension: the uncontrolled (default: chaotic, 4.2 Hz) run, the switch-on
    after control.on_periods, the metrics (settling, forces, power by the paper's eq. 14, chattering, ISO 2631).

    Examples: ridechaos control --controller fuzzy-sliding-delayed --out ctl.nc --plot ctl.png --json
              ridechaos control --compare passive,pyragas,sliding-delayed,fuzzy-sliding-delayed --no-lle --out cmp/
    """
    cfg = _control_config(config, set_)
    from .control.study import run_controlled

    names = [c.strip() for c in compare.split(",")] if compare else [controller or cfg.control.kind]
    if len(set(names)) != len(names):
        raise ConfigError(f"--compare: {compare!r} names a controller twice (its files would overwrite each other)")
    for n in names:
        registry.controller(n, "--compare" if compare else "--controller")
    ctl_bytes = SMALL_BYTES + 17 * 8 * (cfg.control.on_periods + cfg.control.periods) * cfg.solver.steps_per_period \
        / max(cfg.control.output_stride, 1)
    if compare:
        inside = [] if out is None else [(out / f"{n}.nc", "netcdf", "--out", ctl_bytes) for n in names] + [
            (out / "metrics.csv", "table", "--out", SMALL_BYTES), (out / "metrics.md", "table", "--out", SMALL_BYTES),
            (out / "figures_4_6.png", "figure", "--out", FIGURE_BYTES)]
        _outputs((out, "folder", "--out", 0), *inside, (plot, "figure", "--plot", FIGURE_BYTES))
    else:
        _outputs((out, "netcdf", "--out", ctl_bytes), (plot, "figure", "--plot", FIGURE_BYTES))

    def checkpoints(n):
        """With --out, checkpoints beside each controller's file: an interrupted run resumes where it stopped."""
        if out is None:
            return None, None
        f = out / f"{n}.nc" if compare else out
        return str(_checkpoint_path(f)), str(f.parent / f".{f.name}.lle.checkpoint.npz")

    for n in names:
        _outputs(*[(c, "checkpoint", "--out", 0) for c in checkpoints(n) if c is not None])
    runs = []
    for n in names:
        _info(f"running {n} at road.frequency = {cfg.road.frequency:g} Hz ...")
        _compiling(f"the closed-loop kernels for {n}", registry.controller(n).compile_s + (5 if lle else 0))
        ck_run, ck_lle = checkpoints(n)
        runs.append(run_controlled(cfg, n, lle=lle, checkpoint=ck_run, lle_checkpoint=ck_lle))
    if compare:
        from .plots import plot_control_comparison

        if out is not None:
            for r in runs:
                _save_netcdf(r.to_dataset(), out / f"{r.controller}.nc")
            _write_table([_flat_metrics(r.metrics) | {"controller": r.controller} for r in runs], out / "metrics")
            _save(out / "figures_4_6.png", lambda p: plot_control_comparison(runs, p))
        if plot is not None:
            _save(plot, lambda p: plot_control_comparison(runs, p))
        if json_:
            _json_out(_finite({"runs": [r.metrics for r in runs],
                               "success": all(r.success for r in runs)}))
        else:
            for r in runs:
                m = r.metrics
                f = m.get("force_rms_n", {})
                typer.echo(f"{r.controller:<24} chaos removed: {m['chaos_removed']!s:<5}  settling "
                           f"{m.get('settling_time_s', float('nan')):7.2f} s  force RMS "
                           f"{f.get('front', float('nan')):8.1f} / {f.get('rear', float('nan')):8.1f} N"
                           + ("" if r.success else f"  FAILED: {r.status.message}"))
        if not all(r.success for r in runs):
            raise typer.Exit(EXIT_FAILED)
        return
    run = runs[0]
    from .plots import plot_control

    _write(run, out, plot, plot_control)
    if json_:
        _json_out(_finite(run.metrics))
    else:
        m = run.metrics
        typer.echo(f"{run.controller}: {run.status.message}; control on at {run.t_on:.2f} s")
        if "force_rms_n" not in m:  # the run failed before anything could be measured
            raise typer.Exit(EXIT_FAILED)
        typer.echo(f"  chaos removed: {m['chaos_removed']}  (strobe increment {m.get('strobe_increment_last_m')})")
        typer.echo(f"  settling time {m.get('settling_time_s')} s; force RMS front {m['force_rms_n']['front']:.1f} N, "
                   f"rear {m['force_rms_n']['rear']:.1f} N")
        typer.echo(f"  power (paper eq. 14) front {m['power_paper_eq14_w']['front']:.1f} W, "
                   f"rear {m['power_paper_eq14_w']['rear']:.1f} W (paper: 1211.7 W, 411.4 W); with the suspension "
                   f"velocity front {m['power_eq14_velocity_w']['front']:.1f} W, rear "
                   f"{m['power_eq14_velocity_w']['rear']:.1f} W")
    if not run.success:
        raise typer.Exit(EXIT_FAILED)


def _grid(text: str, what: str):
    import numpy as np

    try:
        a, b, n = text.split(":")
        a, b, n = float(a), float(b), int(n)
    except ValueError:
        raise ConfigError(f"{what}: expected START:STOP:COUNT, got {text!r}") from None
    if not (n >= 1 and np.isfinite(a) and np.isfinite(b)) or n > 10**6:
        raise ConfigError(f"{what}: expected a finite range and 1 <= COUNT <= 1e6, got {text!r}")
    from .studies.maps import check_range_text

    vals = np.linspace(a, b, n)
    check_range_text(text, vals, what)
    return vals


@app.command("design")
def design_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: str = typer.Option(..., "--controller", help="pyragas | fuzzy-sliding-ni | sliding-delayed | "
                                   "fuzzy-sliding-delayed"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="TOML file of the design ([control] keys)."),
    json_: bool = JsonOpt,
) -> None:
    """Design a controller from the plant and its orbit: the gains whose controlled orbit has the smallest
    largest Floquet multiplier (Pyragas, the non-invasive sliding law), or the switching gain meeting the
    paper's bound (13) along its own run (the paper's laws).  Prints the design and writes the TOML.

    Example: ridechaos design --controller fuzzy-sliding-ni --out ni.toml; ridechaos control --config ni.toml
    """
    cfg = _control_config(config, set_)
    from .control.design import DESIGNABLE, design

    if controller not in DESIGNABLE:
        raise ConfigError(f"--controller: design knows {', '.join(DESIGNABLE)}, not {controller!r}")
    _outputs((out, "toml", "--out", SMALL_BYTES))
    with _Progress("design") as bar:
        d = design(cfg, controller, progress=bar)
    if out is not None:
        from .io import atomic_path

        def write(p):
            with atomic_path(p) as tmp:
                Path(tmp).write_text(d.to_toml())

        _save(out, write)
    if json_:
        _json_out(_finite(d.summary()))
    else:
        typer.echo(f"{controller}: {d.criterion}")
        for k, v in d.values.items():
            typer.echo(f"  {k} = {v:.6g}")
        if math.isfinite(d.max_abs_multiplier):
            typer.echo(f"  largest |Floquet multiplier| of the controlled orbit: {d.max_abs_multiplier:.4f}")


@app.command("stability")
def stability_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: Optional[str] = typer.Option(None, "--controller", help="Controller (default: control.kind)."),
    kv_heave: Optional[str] = typer.Option(None, "--kv-heave", help="Pyragas gain map: heave velocity gains "
                                           "START:STOP:COUNT [N s/m] (with --kv-pitch)."),
    kv_pitch: Optional[str] = typer.Option(None, "--kv-pitch", help="Pyragas gain map: pitch rate gains "
                                           "START:STOP:COUNT [N m s/rad]."),
    tau: Optional[str] = typer.Option(None, "--tau", help="Pyragas delay map: tau in forcing periods "
                                      "START:STOP:COUNT, against --kv-pitch (each point runs the loop to its orbit)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file of the gain map."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the gain map."),
    json_: bool = JsonOpt,
) -> None:
    """Closed-loop stability: the sliding design's error eigenvalues beside the paper's, the Floquet multipliers of
    the controlled orbit (discretised monodromy of the delay loop), and optionally the map of Pyragas gains that
    stabilise the period-1 UPO (max |multiplier| < 1).

    Examples: ridechaos stability --controller pyragas --json
              ridechaos stability --kv-heave 0:6000:13 --kv-pitch 0:3000:13 --plot gains.png --out gains.nc
    """
    cfg = _control_config(config, set_)
    from .analysis.orbits import RunFailed
    from .control.sliding_delayed import PAPER_EIGENVALUES
    from .control.study import check_stability, stability

    name = controller or cfg.control.kind
    registry.controller(name)
    taus = _grid(tau, "--tau") if tau else None
    gh = _grid(kv_heave, "--kv-heave") if kv_heave else None
    gp = _grid(kv_pitch, "--kv-pitch") if kv_pitch else None
    check_stability(cfg, name, kv_heave=gh, kv_pitch=gp, tau_periods=taus)
    n_map = (0 if gp is None else gp.size) * (gh.size if gh is not None else (taus.size if taus is not None else 0))
    if out is not None and n_map == 0:
        raise ConfigError("--out: the file holds a gain or delay map; give --kv-heave/--kv-pitch or --tau/--kv-pitch")
    if plot is not None and n_map == 0:
        raise ConfigError("--plot: the figure shows a gain or delay map; give --kv-heave/--kv-pitch or --tau/--kv-pitch")
    _outputs((out, "netcdf", "--out", SMALL_BYTES + 16 * n_map), (plot, "figure", "--plot", FIGURE_BYTES))
    _info(f"{name}: controlled orbit at road.frequency = {cfg.road.frequency:g} Hz ...")
    try:
        import contextlib

        what = "Pyragas gain map" if gh is not None else "Pyragas delay map"
        with _Progress(what) if n_map else contextlib.nullcontext() as bar:
            res = stability(cfg, name, kv_heave=gh, kv_pitch=gp, tau_periods=taus, progress=bar)
    except RunFailed as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    summary, fl, eig = res.summary, res.floquet, res.eigenvalues
    if res.dataset is not None:
        from .plots import plot_delay_map, plot_gain_map

        if out is not None:
            _save_netcdf(res.dataset, out)
        if plot is not None:
            figure = plot_gain_map if gh is not None else plot_delay_map
            _save(plot, lambda p: figure(res.dataset, p))
    if json_:
        _json_out(_finite(summary))
    else:
        fmt = lambda z: f"{z.real:.3f}{z.imag:+.3f}j" if abs(z.imag) > 0 else f"{z.real:.3f}"  # noqa: E731
        typer.echo("sliding error eigenvalues (ours):  heave " + ", ".join(fmt(z) for z in eig["heave"])
                   + ";  pitch " + ", ".join(fmt(z) for z in eig["pitch"]))
        typer.echo("paper:                             " + ", ".join(fmt(complex(z)) for z in PAPER_EIGENVALUES))
        typer.echo(f"{name}: controlled orbit multipliers |mu| = "
                   + ", ".join(f"{abs(z):.4f}" for z in fl.multipliers[:6])
                   + f"  ({'stable' if fl.stable else 'UNSTABLE'}; fixed-point residual {fl.residual:.1e})")
        if "delay_map" in summary:
            g = summary["delay_map"]
            typer.echo(f"delay map: the loop settles on a T-periodic orbit at {g['settled_fraction']:.0%} of the points, "
                       f"stable there at {g['stable_fraction']:.0%}")
        if "gain_map" in summary:
            g = summary["gain_map"]
            typer.echo(f"gain map: {g['stable_fraction']:.0%} of the gains stabilise the UPO "
                       f"(uncontrolled max |mu| = {g['upo_max_abs_multiplier']:.4f})")


@app.command("map")
def map_cmd(
    x: str = typer.Option(..., "--x", help="x axis: section.key=START:STOP:COUNT (or a comma list)."),
    y: str = typer.Option(..., "--y", help="y axis: section.key=START:STOP:COUNT (or a comma list)."),
    quantity: str = typer.Option("regime,max_abs_x_b", "--quantity", help="Comma-separated: regime, period, converging, "
                                 "max_abs_x_b, max_abs_theta, lle (the largest exponent: twice the time), dynamics, validity, "
                                 "stop forces and fractions; ride: a_w, vdv, dlc_f, dlc_r, travel_rms_f, travel_rms_r "
                                 "(one run of ride.duration s per point, any road; a_w with a dlc also draws the "
                                 "comfort / road-holding carpet); with --controller also control_success, "
                                 "force_rms_f, force_rms_r (no lle)."),
    controller: Optional[str] = typer.Option(None, "--controller", help="Map the closed loop of this controller "
                                             "(switched on after --transient periods; ogy excepted)."),
    store: Path = typer.Option(..., "--store", help="Zarr store (a folder); an existing one is resumed."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    periods: int = typer.Option(200, "--periods", help="Forcing periods kept after the transient."),
    transient: int = typer.Option(200, "--transient", help="Forcing periods discarded first."),
    chunk: int = typer.Option(16, "--chunk", help="Chunk side (points): one batched task and one store region."),
    scheduler: str = typer.Option("local", "--scheduler", help="local (in-process, all cores) | processes (a local "
                                  "dask.distributed cluster) | tcp://HOST:PORT (an existing dask scheduler)."),
    plot: Optional[Path] = PlotOpt,
    json_: bool = JsonOpt,
) -> None:
    """A map over two config keys: each chunk of the grid is one batched, all-core ensemble and one region of
    the Zarr store; rerunning with the same store computes only the missing chunks.  With --controller the
    controller is switched on after --transient periods and the map shows where it succeeds.

    Examples: ridechaos map --x road.frequency=1:6:200 --y road.amplitude=0.01:0.1:100 --quantity regime,max_abs_x_b
              --store map.zarr --plot map.png --json;
              ridechaos map --x road.frequency=3:5:40 --y road.amplitude=0.02:0.1:20 --controller pyragas
              --quantity control_success,regime,force_rms_f --store ctl.zarr --plot ctl.png
    """
    import warnings

    import numpy as np

    from .analysis.classify import LABELS
    from .studies.maps import parameter_map, parse_axis

    cfg = _load(config, set_)
    ax, ay = parse_axis(x, "--x"), parse_axis(y, "--y")
    if ax.key == ay.key:
        raise ConfigError("--y: the two axes must vary different keys")
    qs = tuple(q.strip() for q in quantity.split(",") if q.strip())
    if len(set(qs)) != len(qs):
        raise ConfigError(f"--quantity: {quantity!r} names a quantity twice")
    if periods < 16 or transient < 0:
        raise ConfigError("--periods/--transient: need periods >= 16 and transient >= 0")
    from .studies.maps import check_request, map_store_bytes

    check_request(qs, controller, periods, chunk, scheduler, x=ax, y=ay, transient=transient)  # before any work
    _outputs((store, "store", "--store", map_store_bytes(ax, ay, qs)), (plot, "figure", "--plot", FIGURE_BYTES))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        with _Progress(f"map {ay.values.size} x {ax.values.size}") as bar:
            ds = parameter_map(cfg, ax, ay, quantities=qs, store=store, chunk=chunk, periods=periods,
                               transient=transient, progress=bar, scheduler=scheduler, controller=controller,
                               command_line=_command_line())
    _info(f"wrote {store}")
    if plot is not None:
        from .plots import plot_map

        _save(plot, lambda p: plot_map(ds, p))
    summary = {"store": str(store), "shape": [int(ay.values.size), int(ax.values.size)], "x_key": ax.key,
               "y_key": ay.key, "done_fraction": float(ds["done"].values.mean())}
    if "regime" in qs:
        codes, counts = np.unique(ds["regime"].values, return_counts=True)
        summary["regime_counts"] = {LABELS[int(c)]: int(n) for c, n in zip(codes, counts) if c >= 0}
    if "control_success" in qs:
        v = ds["control_success"].values
        summary["controller"] = controller
        summary["control_success_fraction"] = float((v == 1).sum() / max((v >= 0).sum(), 1))
    if json_:
        _json_out(_finite(summary))
    else:
        typer.echo(f"map {summary['shape'][0]} x {summary['shape'][1]} in {store}: "
                   + ", ".join(f"{k} {v}" for k, v in summary.get("regime_counts", {}).items())
                   + (f"; control succeeds at {summary['control_success_fraction']:.0%}"
                      if "control_success_fraction" in summary else ""))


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
    cfg = _load(config, set_)
    from .analysis.ride import ride
    from .plots import plot_ride
    from .roads import KMH

    speeds = _grid(speeds_kmh, "--speeds-kmh")
    if not all(v > 0 for v in speeds):
        raise ConfigError(f"--speeds-kmh: the speeds must be > 0, got {speeds_kmh!r}")
    if realisations < 1 or realisations > 10**4:
        raise ConfigError(f"--realisations: expected 1 .. 10000, got {realisations}")
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(transient) and 0 <= transient < duration):
        raise ConfigError(f"--duration/--transient: need 0 <= transient < duration, got {transient!r}, {duration!r}")
    _outputs((out, "netcdf", "--out", SMALL_BYTES + 64.0 * speeds.size * realisations * 40),
             (plot, "figure", "--plot", FIGURE_BYTES))
    with _Progress("ride") as bar:
        res = ride(cfg, speeds * KMH, realisations=realisations, duration=duration, transient=transient,
                   progress=bar)
    _write(res, out, plot, plot_ride)
    if json_:
        _json_out(_finite(res.summary()))
    else:
        sm = res.summary()
        for i, v in enumerate(sm["speeds_kmh"]):
            aw = sm.get("a_w_seat_m_s2", {}).get("mean", [None] * len(sm["speeds_kmh"]))[i]
            dlc = sm.get("dlc_rear", {}).get("mean", [None] * len(sm["speeds_kmh"]))[i]
            typer.echo(f"{v:7.1f} km/h  a_w seat {aw if aw is None else format(aw, '.3f')} m/s^2  "
                       f"DLC rear {dlc if dlc is None else format(dlc, '.3f')}  "
                       f"{sm['comfort_reaction_of_the_mean_seat_a_w'][i] if sm['comfort_reaction_of_the_mean_seat_a_w'] else ''}")
    if res.failed.any():
        _info(f"{int(res.failed.sum())} of {res.failed.size} runs failed: {res.messages[0]}")
        raise typer.Exit(EXIT_FAILED)


@app.command("robustness")
def robustness_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: Optional[str] = typer.Option(None, "--controller", help="Controller (default: control.kind)."),
    samples: Optional[int] = typer.Option(None, "--samples", "-n", help="Monte Carlo plants (default: "
                                          "robustness.samples = 200)."),
    lle: bool = typer.Option(False, "--lle/--no-lle", help="Also require a negative closed-loop Lyapunov "
                             "exponent per case (about 3x the time)."),
    fullcar: bool = typer.Option(True, "--fullcar/--no-fullcar", help="Also drive the 7-DOF full car at the "
                                 "track phases robustness.fullcar_phases (unmodeled dynamics)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file of the per-case factors and verdicts."),
    json_: bool = JsonOpt,
) -> None:
    """Robustness to plant uncertainty, the controller designed on the nominal car: the paper's test (body mass
    and pitch inertia +8 %), the 7-DOF full car at several left/right track phases (unmodeled dynamics), then a
    Monte Carlo over every vehicle parameter (+-10 %, seeded).

    Examples: ridechaos robustness --controller fuzzy-sliding-delayed --json
              ridechaos robustness --controller pyragas -n 50 --set robustness.spread=0.2 --out mc.nc
    """
    cfg = _control_config(config, set_)
    from .control.robustness import robustness

    name = controller or cfg.control.kind
    registry.controller(name)
    if samples is not None and samples < 0:
        raise ConfigError(f"--samples: must be >= 0, got {samples}")
    _outputs((out, "netcdf", "--out", SMALL_BYTES + 2048 * (samples if samples is not None else cfg.robustness.samples)))
    with _Progress(f"{name}: nominal, mass x{cfg.robustness.mass_factor:g}, Monte Carlo") as bar:
        res = robustness(cfg, name, samples=samples, lle=lle, fullcar=fullcar, progress=bar)
    if out is not None:
        _write(res, out, None, None)
    s = res.summary()
    if json_:
        _json_out(_finite(s))
    else:
        typer.echo(f"{name} at road.frequency = {cfg.road.frequency:g} Hz")
        for label, v in (("nominal", s["nominal"]), (f"mass x{res.mass_factor:g}", s["mass_perturbed"])):
            typer.echo(f"  {label:<12} chaos removed: {v['success']!s:<5}  settling {v['settling_time_s']:.2f} s")
        for fcase in s["fullcar"]:
            typer.echo(f"  full car, track phase {fcase['track_phase_rad']:.3g} rad: chaos removed: "
                       f"{fcase['success']!s:<5} (uncontrolled periodic: {fcase['uncontrolled_periodic']}, "
                       f"max |roll| {fcase['max_abs_roll_rad']:.4f} rad)")
        if not res.cases:
            typer.echo("  Monte Carlo: no plants (--samples 0)")
        else:
            typer.echo(f"  Monte Carlo: {len(res.cases)} plants (+-{res.spread:.0%}, seed {res.seed}): success rate "
                       f"{s['success_rate']:.1%}; already periodic without control: "
                       f"{s['uncontrolled_periodic_fraction'] or 0:.1%}")
    if not (s["nominal"]["run_completed"] and s["mass_perturbed"]["run_completed"]):
        raise typer.Exit(EXIT_FAILED)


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
    from .report import reproduce

    cfg = _load(config, set_)
    from .report import estimated_report_bytes

    _outputs((out, "folder", "--out", estimated_report_bytes(quick)))
    _compiling("the kernels of the study")
    summary = reproduce(cfg, out, quick=quick, log=_info, use_cache=cache,
                        command_line=_command_line())
    if json_:
        _json_out(_finite({"success": summary["success"], "out": str(out), "claims": summary["claims"],
                           "timing": summary["timing"]}))
    if not summary["success"]:
        raise typer.Exit(EXIT_FAILED)


@app.command("info")
def info_cmd(
    file: Path = typer.Argument(..., help="A NetCDF file, a map's Zarr store or a report folder."),
    show_config: bool = typer.Option(True, "--show-config/--no-show-config", help="Also print the full configuration."),
    json_: bool = JsonOpt,
) -> None:
    """The provenance of an output: the package version that wrote it, the command line, the configuration
    hash and the full configuration.

    Example: ridechaos info run.nc;  ridechaos info report/ --no-show-config --json
    """
    from .io import read_provenance

    prov = read_provenance(file)
    if not show_config:
        prov.pop("config_toml", None)
    if json_:
        _json_out(prov)
        return
    for k in ("ridechaos_version", "code_digest", "command_line", "config_digest"):
        typer.echo(f"{k + ':':<20}{prov.get(k, '(not recorded)')}")
    if show_config:
        typer.echo("configuration:" if "config_toml" in prov else "configuration:      (not recorded)")
        if "config_toml" in prov:
            typer.echo(prov["config_toml"].rstrip())

cache_app = typer.Typer(help="The compiled-kernel cache: where it is, what it holds; clear it.", no_args_is_help=True,
                        add_completion=False, rich_markup_mode=None)
app.add_typer(cache_app, name="cache")


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024


@cache_app.command("info")
def cache_info_cmd(json_: bool = JsonOpt) -> None:
    """Where the compiled kernels are kept ($RIDECHAOS_CACHE_DIR or the user cache folder), the key of this
    installation (compiled sources, numba/llvmlite/numpy versions, CPU), its size and entries, and the other
    keys' folders (other versions or sources: `ridechaos cache clear --stale` removes them).

    Example: ridechaos cache info --json
    """
    from . import _cache

    info = _cache.info()
    if json_:
        _json_out(info)
        return
    typer.echo(f"{'root:':<18}{info['root']}")
    typer.echo(f"{'key:':<18}{info['key']}" + ("" if info["numba_supported"] else
               f"  (numba {info['key_parts']['numba']} untested: numba's own cache is used instead)"))
    typer.echo(f"{'entries:':<18}{info['entries']} compiled kernels, {_size(info['bytes'])} in {info['folder']}")
    for k, v in info["key_parts"].items():
        typer.echo(f"  {k + ':':<16}{v if len(v) < 80 else v[:77] + '...'}")
    if info["other_keys"]:
        typer.echo(f"{'other keys:':<18}{len(info['other_keys'])} folders, "
                   f"{_size(sum(o['bytes'] for o in info['other_keys']))} (stale for this installation)")


@cache_app.command("clear")
def cache_clear_cmd(stale: bool = typer.Option(False, "--stale", help="Only the other keys' folders.")) -> None:
    """Remove the compiled kernels (every key's folder, or with --stale all but this installation's); the next
    run compiles again.

    Example: ridechaos cache clear
    """
    from . import _cache

    freed = _cache.clear(stale_only=stale)
    typer.echo(f"removed {_size(freed)} from {_cache.cache_root()}")


def _warmup_runs() -> dict[str, list[list[str]]]:
    """Each command's kernels, compiled by running it on a tiny case (same types as a full run: only the
    sizes differ).  OUT stands for a temporary folder."""
    few = ["--transient", "1", "--periods", "20"]
    sweep = ["--set", "sweep.num=2", "--set", "sweep.transient_periods=1", "--set", "sweep.record_periods=2"]
    ctl = ["--set", "control.on_periods=2", "--set", "control.periods=2"]
    return {
        "simulate": [["simulate", "--periods", "2"], ["simulate", "--periods", "2", "--out", "OUT/s.nc"],
                     ["simulate", "--periods", "2", "--set", "solver.method=dopri5"]],
        "sweep": [["sweep", *sweep]],
        "lyapunov": [["lyapunov", "--transient", "1", "--periods", "10"],
                     ["lyapunov", "--transient", "1", "--periods", "10", "--spectrum"]],
        "poincare": [["poincare", "--transient", "1", "--periods", "2"],
                     ["poincare", "--transient", "1", "--periods", "2", "--plane", "v_b=0"]],
        "bifurcation": [["bifurcation", *sweep]],
        "spectrum": [["spectrum", *few]],
        "classify": [["classify", *few]],
        "upo": [["upo", "--max-period", "1", "--transient", "1", "--periods", "20"]],
        "continue": [["continue", "--start", "2.0", "--stop", "2.1"]],
        "control": [["control", "--controller", c, *ctl] for c in registry.controllers()],
        "stability": [["stability", "--controller", "pyragas", *ctl]],
        "robustness": [["robustness", "--controller", "pyragas", "--samples", "2", "--no-fullcar", *ctl]],
        "ride": [["ride", "--set", "road.kind=iso8608", "--set", "road.length=300", "--speeds-kmh", "20:20:1",
                  "--duration", "12", "--transient", "10"]],
        "map": [["map", "--x", "road.frequency=3:4:2", "--y", "road.amplitude=0.05:0.08:2", "--periods", "16",
                 "--transient", "1", "--store", "OUT/m.zarr", "--quantity", "regime,max_abs_x_b,lle"],
                ["map", "--x", "road.frequency=3:4:2", "--y", "road.amplitude=0.05:0.08:2", "--periods", "16",
                 "--transient", "1", "--store", "OUT/c.zarr", "--controller", "pyragas",
                 "--quantity", "control_success,regime"]],
    }


@app.command("warmup")
def warmup_cmd(
    commands: Optional[List[str]] = typer.Argument(None, help="Commands whose kernels to compile (default: all)."),
    all_: bool = typer.Option(False, "--all", help="Every command's kernels (what `reproduce` needs and more)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Compile ahead of time: run each command on a tiny case so that its kernels are in the cache (for
    container images and cluster nodes; the dask workers of `map --scheduler` share the same cache).
    Kernels depend on the model's kinds (road kind, solver method), so give the --config you will run.

    Example: ridechaos warmup control map;  ridechaos warmup --all
    """
    import contextlib
    import io
    import tempfile
    import time

    from ._cache import cache_dir

    runs = _warmup_runs()
    names = list(runs) if (all_ or not commands) else list(commands)
    for n in names:
        if n not in runs:
            raise ConfigError(f"warmup: {n!r} is not one of {', '.join(runs)}")
    common = (["--config", str(config)] if config else []) + [a for s in (set_ or []) for a in ("--set", s)]
    t0 = time.perf_counter()
    quiet = _state["quiet"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in names:
            t = time.perf_counter()
            _info(f"warmup {n} ...")
            for argv in runs[n]:
                argv = [a.replace("OUT", tmp) for a in argv] + common
                _state["quiet"] = True
                try:
                    with contextlib.redirect_stdout(io.StringIO()):
                        rc = app(args=["--quiet", *argv], prog_name="ridechaos", standalone_mode=False)
                except typer.Exit as exc:
                    rc = exc.exit_code
                finally:
                    _state["quiet"] = quiet
                if rc not in (None, 0, EXIT_FAILED):  # a tiny case may "fail" (e.g. not settled): compiled all the same
                    raise ConfigError(f"warmup {n}: `ridechaos {' '.join(argv)}` ended with exit code {rc}")
            _info(f"warmup {n}: {time.perf_counter() - t:.1f} s")
    _info(f"warmup done in {time.perf_counter() - t0:.1f} s; kernels in {cache_dir()}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: every bad input ends in one line on stderr and exit code 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    _state["argv"] = list(argv)
    if "-q" in argv or "--quiet" in argv:  # accepted anywhere on the line, not only before the command
        argv = [a for a in argv if a not in ("-q", "--quiet")]
        _state["quiet"] = True
        argv.insert(0, "--quiet")
    from . import _checkpoint
    from .outputs import failures, reset_failures

    reset_failures()
    try:
        # a finished run's checkpoint is removed only once its outputs are written (kept if a write fails)
        with _checkpoint.removal_deferred() as finished, _CompileNotice(argv):
            try:
                rv = app(args=argv, prog_name="ridechaos", standalone_mode=False)
            except typer.Exit as exc:
                if exc.exit_code in (0, EXIT_FAILED) and not failures():
                    _checkpoint.drop(finished)
                raise
            if not failures() and rv in (None, 0, EXIT_FAILED):
                _checkpoint.drop(finished)
    except ConfigError as exc:
        typer.echo(f"error: {exc}", err=True)
        return EXIT_BAD_INPUT
    except typer.Exit as exc:
        if exc.exit_code == 130:  # typer's own handling of Ctrl-C
            typer.echo("error: interrupted", err=True)
        return EXIT_FAILED if failures() and exc.exit_code == 0 else exc.exit_code
    except OutputFailed as exc:  # a write during the run failed; what was written is kept and said
        typer.echo(f"error: {exc}".replace("\n", " "), err=True)
        return EXIT_FAILED
    except OSError as exc:  # the storage failed somewhere not foreseen: one line, not a traceback
        if os.environ.get("RIDECHAOS_DEBUG"):
            raise
        from .outputs import describe

        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        typer.echo(f"error: a file operation failed{where}: {describe(exc)}", err=True)
        return EXIT_FAILED
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("error: interrupted", err=True)
        return 130
    except (MemoryError, ArithmeticError, __import__("numpy").linalg.LinAlgError) as exc:
        if os.environ.get("RIDECHAOS_DEBUG"):
            raise
        typer.echo(f"error: the computation failed: {type(exc).__name__}: {exc}".replace("\n", " "), err=True)
        return EXIT_FAILED
    except typer.TyperException as exc:  # usage errors: unknown option, bad value, missing argument
        msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        ctx = getattr(exc, "ctx", None)
        name = getattr(getattr(ctx, "command", None), "name", None)
        hint = f" (see `ridechaos {name} --help`)" if name and name != "ridechaos" else ""
        typer.echo(f"error: {msg}{hint}".replace("\n", " "), err=True)
        return EXIT_BAD_INPUT
    if rv == 130:  # typer returns Ctrl-C's exit code when not standalone
        typer.echo("error: interrupted", err=True)
    rv = rv if isinstance(rv, int) else 0
    if failures() and rv in (0, EXIT_FAILED):  # an output could not be written: said, and kept elsewhere
        return EXIT_FAILED
    return rv


if __name__ == "__main__":
    sys.exit(main())
