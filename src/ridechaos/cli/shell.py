"""What every command shares: the quiet flag, loading the configuration, the output checks made before the
work, saving a finished output (a failed write keeps the result elsewhere), the progress bar, the
"compiling ..." notice.  The entry point that maps every bad input to one line and exit code 2 is
:func:`ridechaos.cli.entry.main`."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ..config import load_config

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

state = {"quiet": False}

ConfigOpt = typer.Option(None, "--config", "-c", help="TOML configuration file (see `ridechaos config`).")
SetOpt = typer.Option(None, "--set", "-s", help="Override one key: section.key=value (repeatable).")
JsonOpt = typer.Option(False, "--json", help="Print a JSON summary on stdout.")
OutOpt = typer.Option(None, "--out", "-o", help="NetCDF file to write.")
PlotOpt = typer.Option(None, "--plot", help="Figure to write (png/svg/pdf).")

#: Compile seconds of a command's kernels in an empty cache on the reference 2-core machine
#: (benchmarks/bench_compile.py, 2026-12-17; docs/performance.md), for the "compiling ..." notice.
COMPILE_ESTIMATE_S = {"simulate": 5, "sweep": 5, "lyapunov": 10, "poincare": 8, "bifurcation": 5,
                      "spectrum": 5, "classify": 15, "upo": 10, "continue": 10, "curves": 10, "basins": 30, "control": 15,
                      "stability": 20, "robustness": 40, "map": 10, "reproduce": 110, "ride": 20}


def info(msg: str) -> None:
    """A progress line on stderr (silent with --quiet)."""
    if not state["quiet"]:
        typer.echo(msg, err=True)


def echo(msg: str) -> None:
    typer.echo(msg)


def fail(msg: str | None = None) -> typer.Exit:
    """The exit of a run that failed (exit code 1), with ``msg`` on stderr."""
    if msg:
        typer.echo(f"error: {msg}", err=True)
    return typer.Exit(EXIT_FAILED)


def compiling(what: str, seconds: float | None = None) -> None:
    """Name what the command is about to compile (shown only if numba has to compile it)."""
    state["compiling"] = (what, seconds)


def command_line() -> list[str]:
    """The command line of this invocation (recorded in every output)."""
    return ["ridechaos"] + list(state.get("argv", sys.argv[1:]))


def load(config: Optional[Path], sets: Optional[List[str]], defaults=None):
    """The configuration of ``--config`` with ``--set`` applied, recorded in every file the command writes."""
    cfg = load_config(config, sets or [], defaults=defaults)
    state["config"] = cfg
    return cfg


def json_out(obj) -> None:
    """``obj`` as JSON on stdout, non-finite numbers as null (:func:`ridechaos.io.finite_json`)."""
    from ..io import finite_json

    typer.echo(json.dumps(finite_json(obj), indent=2, allow_nan=False, default=float))


def outputs(*targets) -> None:
    """Check before the work that every output can be written: ``(path or None, kind, option, bytes)`` each
    (:func:`ridechaos.outputs.check_outputs`; a problem is bad input, exit 2)."""
    from ..outputs import Target, check_outputs

    check_outputs([Target(Path(p), k, o, n) for p, k, o, n in targets if p is not None])


def files(out, plot, netcdf_bytes, ckpt=None) -> None:
    """The output checks of a command writing a NetCDF ``out`` (and its checkpoint ``ckpt``) and a figure
    ``plot`` (each when given)."""
    from ..studies.sizes import FIGURE_BYTES

    outputs((out, "netcdf", "--out", netcdf_bytes), (ckpt, "checkpoint", "--out", 0),
            (plot, "figure", "--plot", FIGURE_BYTES))


def checkpoint(out: Optional[Path]) -> str | None:
    """The checkpoint beside ``out`` that lets an interrupted run resume where it stopped (None without out)."""
    from .._checkpoint import checkpoint_path

    return None if out is None else str(checkpoint_path(out))


def save(path, write, what: str = "") -> None:
    """Write one finished output; a failure keeps the result in a recovery file and makes the exit code 1
    (:func:`ridechaos.outputs.save_output`)."""
    from ..outputs import save_output

    got = save_output(Path(path), write, what)
    if got is not None and Path(got) == Path(path):
        info(f"wrote {path}")


def save_netcdf(dataset, path) -> None:
    from ..io import write_netcdf

    save(path, lambda p: write_netcdf(dataset, p, command_line=command_line(), config=state.get("config")))


def write(res, out, plot, plotter) -> None:
    """``res.to_dataset()`` to the NetCDF ``out`` and ``plotter(res, path)`` to ``plot`` (each when given)."""
    if out is not None:
        save_netcdf(res.to_dataset(), out)
    if plot is not None:
        save(plot, lambda p: plotter(res, p))


def write_text(path: Path, text: str) -> None:
    from ..io import atomic_path

    def put(p):
        with atomic_path(p) as tmp:
            Path(tmp).write_text(text)

    save(path, put)


class Progress:
    """A rich progress bar on stderr (silent with --quiet); called as ``progress(done, total)``."""

    def __init__(self, description: str, enabled: bool = True):
        self.description = description
        self.enabled = enabled
        self.bar = None
        self.task = None

    def __enter__(self):
        if self.enabled and not state["quiet"]:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TimeRemainingColumn
            from rich.progress import Progress as Bar

            self.bar = Bar("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                           TimeRemainingColumn(), console=Console(stderr=True), transient=True)
            self.bar.__enter__()
            state["live"] = True
            self.task = self.bar.add_task(self.description, total=None)
        return self

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=done, total=total)

    def __exit__(self, *exc):
        if self.bar is not None:
            state["live"] = False
            self.bar.__exit__(*exc)


class CompileNotice:
    """Says on stderr, once per thing compiled, that the kernels are being compiled (first run only), with a
    rich spinner on a terminal; silent with --quiet and when everything comes from the cache."""

    def __init__(self, argv: list[str]):
        self.command = next((a for a in argv if not a.startswith("-")), "")
        self.help = "--help" in argv
        self.said: set[str] = set()
        self.status = None
        self.watch = None

    def __enter__(self):
        state.pop("compiling", None)  # named afresh by each command (main may run several in one process)
        if self.command in COMPILE_ESTIMATE_S and not self.help:
            from .._cache import watch_compilation

            self.watch = watch_compilation(self._start, self._end)
            self.watch.__enter__()
        return self

    def __exit__(self, *exc):
        self._end(0.0)
        if self.watch is not None:
            self.watch.__exit__(*exc)

    def _start(self) -> None:
        if state["quiet"]:
            return
        what, seconds = state.get("compiling") or (f"the kernels of `ridechaos {self.command}`", None)
        seconds = COMPILE_ESTIMATE_S.get(self.command) if seconds is None else seconds
        if what not in self.said:
            self.said.add(what)
            about = f", about {seconds:.0f} s" if seconds and seconds < 120 else (
                f", about {seconds / 60:.0f} min" if seconds else "")
            from .._cache import cache_root

            typer.echo(f"compiling {what} (first run only{about}; kept in {cache_root()})", err=True)
        if sys.stderr.isatty() and not state.get("live") and self.status is None:
            from rich.console import Console
            from rich.progress import Progress as Bar, SpinnerColumn, TextColumn, TimeElapsedColumn

            self.status = Bar(SpinnerColumn(), TextColumn("compiling"), TimeElapsedColumn(),
                              console=Console(stderr=True), transient=True)
            self.status.add_task("compiling", total=None)
            self.status.start()

    def _end(self, seconds: float) -> None:
        if self.status is not None:
            self.status.stop()
            self.status = None
